"""Impact ranges of many measured firings at a few elevations, in one batched integration.

``srm campaign`` needs the range of every firing at the standard elevations (45 and
20 deg). One :func:`srm_flight.cli.fly` per firing and elevation costs 0.3-0.6 s (the
whole trajectory recorded every 5 ms, a probe flight for the critical period); here the
flights of many firings are integrated together by :class:`srm_flight.batch.BatchFlight`
(the core of ``srm fly`` and ``srm fly dispersion``): the cost of a step is shared by
every sample, so a batch of 100 flights costs little more than one.

Each firing's thrust is the curve ``srm fly --thrust BAG`` flies
(:func:`srm_flight.thrust.load_thrust`: block mean to 1 kHz and
:func:`~srm_flight.thrust.condition_thrust`); each sample is the deterministic flight of
the rocket file (no wind, file misalignment) at one elevation, on the launch rail, with
the firing's burnout declared, exactly as :func:`srm_flight.trajectory.simulate` sets it
up. The batch core's thrust rows share one knot table, so firings are grouped by their
knots: curves whose knots coincide (to :data:`KNOT_TOL`) with the longest curve of the
group share its table, each row padded with zero thrust beyond its own record (after its
burnout, where the thrust is off anyway); curves with other knots (another sample rate)
or another mass-flow route make groups of their own.

Agreement with ``srm fly``: each sample's trajectory depends on its own inputs only, so
the range is the one ``srm fly BAG --elevation E`` prints, up to the rounding difference
between the batch core's array loop and its float loop for one flight (documented to
1e-9 in :mod:`srm_flight._scalar`) and the knot shift of at most :data:`KNOT_TOL`; the
tests hold it to a relative 1e-9. This module never imports rclpy.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from srm_flight._scalar import SCALAR_MAX
from srm_flight.batch import (
    IMPACT,
    NO_IMPACT,
    RUNNING,
    STATUS_TEXT,
    STUCK_ON_RAIL,
    BatchFlight,
    BatchThrust,
    SampleInputs,
)
from srm_flight.errors import FlightError
from srm_flight.rocket import Rocket, load_rocket
from srm_flight.thrust import ThrustCurve, load_thrust
from srm_flight.trajectory import check_elevation

__all__ = ['ARRAY_MIN', 'KNOT_TOL', 'T_MAX', 'RangeResult', 'batch_ranges', 'fly_ranges']

#: Largest difference, s, between a curve's knot times and its group's table (1 ns: the
#: block-mean time bases of bags at one rate differ by rounding only, ~1e-16 s).
KNOT_TOL = 1e-9
#: Fewest flights of a knot group integrated as one array batch: the array loop's cost per
#: step is nearly independent of its width (~2.5 s for a flight whatever the batch up to
#: ~50 samples; ~30 ms more per flight beyond), the float loop's ~0.15 s per flight; smaller
#: groups are flown :data:`srm_flight._scalar.SCALAR_MAX` samples at a time in floats.
ARRAY_MIN = 17
#: Longest ballistic flight after burnout, s (as :meth:`srm_flight.trajectory.Flight.finish`).
T_MAX = 1000.0


@dataclass
class RangeResult:
    """Ranges of one firing: ``range_m[k]`` m at ``elevations[k]`` deg (NaN: see ``errors[k]``)."""

    source: str
    elevations: tuple[float, ...]
    range_m: list[float]
    errors: list[str]


def _groups(curves: Sequence[ThrustCurve]) -> list[list[int]]:
    """Indices of the curves sharing one knot table (longest first in each group)."""
    order = sorted(range(len(curves)), key=lambda i: (-len(curves[i].t), i))
    groups: list[list[int]] = []
    for i in order:
        c = curves[i]
        for g in groups:
            ref = curves[g[0]]
            n = len(c.t)
            same_route = (c.mdot is None) == (ref.mdot is None)
            if same_route and n <= len(ref.t) and float(np.max(np.abs(c.t - ref.t[:n]))) <= KNOT_TOL:
                g.append(i)
                break
        else:
            groups.append([i])
    return groups


def _fly_group(
    rocket: Rocket, curves: Sequence[ThrustCurve], elevations: tuple[float, ...]
) -> tuple[np.ndarray, np.ndarray]:
    """(range m, status) arrays of shape ``(len(curves), len(elevations))`` for one knot group."""
    n = len(curves)
    knots = curves[0].t
    K = len(knots)
    F = np.zeros((n, K))
    mdot = None if curves[0].mdot is None else np.zeros((n, K))
    for i, c in enumerate(curves):
        F[i, : len(c.t)] = c.F
        if mdot is not None:
            mdot[i, : len(c.t)] = c.mdot
    parts = []
    for el in elevations:
        inp = SampleInputs.nominal(rocket, n, elevation_deg=el)
        inp.thrust_row = np.arange(n)
        parts.append(inp)
    inputs = SampleInputs.concatenate(parts)
    burnout = np.array([c.burnout_time for c in curves])
    batch = BatchFlight(rocket, BatchThrust(knots, F, mdot), inputs)
    t_b = np.tile(burnout, len(elevations))
    batch.declare_burnout(t_b)
    # as Flight: to burnout, then a flight still on the rail is over (srm fly's error), the
    # others fly on to impact (steps end at burnout anyway: the same steps as one run)
    batch.advance(t_b)
    stuck = batch.on_rail & (batch.status == RUNNING)
    batch.status[stuck] = STUCK_ON_RAIL
    out = batch.run(t_max=float(burnout.max()) + T_MAX)
    shape = (len(elevations), n)
    return out.range.reshape(shape).T, out.status.reshape(shape).T


def _status_text(status: int, curve: ThrustCurve, rocket: Rocket) -> str:
    if status == STUCK_ON_RAIL:  # the words of srm fly (Flight.finish)
        return (
            f'thrust ended at t = {curve.burnout_time:.3f} s with the rocket still on the launch rail '
            f'(thrust too low for the rocket mass {rocket.m0:g} kg)'
        )
    if status == NO_IMPACT:
        return f'no impact within {T_MAX:g} s of flight'
    return STATUS_TEXT.get(int(status), f'flight status {status}')


def batch_ranges(
    curves: Sequence[ThrustCurve], elevations: Sequence[float], rocket: Rocket | str = 'r127'
) -> list[RangeResult]:
    """Range of every curve at every elevation (see the module docstring).

    Parameters
    ----------
    curves : sequence of ThrustCurve
        Thrust from ignition (:func:`~srm_flight.thrust.load_thrust`), one per firing.
    elevations : sequence of float
        Launch elevations, deg, each in (0, 90).
    rocket : Rocket or str
        Rocket (or its data file / shipped name).

    Returns
    -------
    list of RangeResult
        In the order of ``curves``; a flight that does not land gives NaN and the reason.

    Raises
    ------
    FlightError
        An elevation outside (0, 90) deg, or a bad rocket file.
    """
    els = tuple(float(e) for e in elevations)
    for el in els:
        check_elevation(el)
    r = load_rocket(rocket) if isinstance(rocket, str) else rocket
    results = [
        RangeResult(source=c.source, elevations=els, range_m=[math.nan] * len(els), errors=[''] * len(els))
        for c in curves
    ]
    if not els:
        return results
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')  # mass and stability warnings: srm fly prints them
        for group in _groups(curves):
            step = len(group) if len(group) * len(els) >= ARRAY_MIN else max(1, SCALAR_MAX // len(els))
            for a in range(0, len(group), step):
                g = group[a : a + step]
                rng, status = _fly_group(r, [curves[i] for i in g], els)
                for row, i in enumerate(g):
                    for k in range(len(els)):
                        if status[row, k] == IMPACT:
                            results[i].range_m[k] = float(rng[row, k])
                        else:
                            results[i].errors[k] = _status_text(int(status[row, k]), curves[i], r)
    return results


def fly_ranges(
    sources: Sequence[str | Path], elevations: Sequence[float], rocket: Rocket | str = 'r127'
) -> list[RangeResult]:
    """:func:`batch_ranges` of thrust sources (bag directories, ``.csv``, ``.eng``), as ``srm fly``
    loads them; a source that cannot be loaded gives NaN ranges and its one-line error."""
    els = tuple(float(e) for e in elevations)
    curves: list[ThrustCurve] = []
    where: list[int] = []
    out: list[RangeResult | None] = []
    for s in sources:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter('ignore')
                curves.append(load_thrust(str(s)))
        except FlightError as exc:
            text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            out.append(RangeResult(str(s), els, [math.nan] * len(els), [text] * len(els)))
            continue
        where.append(len(out))
        out.append(None)
    for i, res in zip(where, batch_ranges(curves, els, rocket), strict=True):
        out[i] = res
    return [r for r in out if r is not None]
