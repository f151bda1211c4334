"""Batched impact ranges of many firings (srm campaign) against ``srm fly`` one flight at a time."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from srm_flight.cli import fly
from srm_flight.errors import FlightError
from srm_flight.ranges import ARRAY_MIN, _groups, batch_ranges, fly_ranges
from srm_flight.rocket import load_rocket
from srm_flight.thrust import load_thrust, synthetic_thrust
from srm_flight.trajectory import simulate

ROOT = Path(__file__).resolve().parents[2]
BAGS = sorted(str(p) for p in (ROOT / 'bags').iterdir() if (p / 'metadata.yaml').is_file())
#: Relative agreement with srm fly: the batch core's array and float loops (srm_flight._scalar).
REL = 1e-9


def _fly(source: str, el: float) -> float:
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        return float(fly(source, el).summary.contract()['range_m'])


@pytest.fixture(scope='module')
def reference() -> dict[tuple[str, float], float]:
    """srm fly's range of each shipped firing at three elevations."""
    return {(b, el): _fly(b, el) for b in BAGS for el in (45.0, 20.0, 60.0)}


def test_shipped_firings_share_one_knot_table():
    curves = [load_thrust(b) for b in BAGS]
    assert len({len(c.t) for c in curves}) == len(curves) == 4  # four records of their own length
    assert _groups(curves) == [sorted(range(4), key=lambda i: -len(curves[i].t))]


def test_array_batch_equals_srm_fly(reference):
    """4 firings x 5 elevations = one array batch of 20 flights (>= ARRAY_MIN)."""
    els = (45.0, 20.0, 60.0, 30.0, 75.0)
    assert len(BAGS) * len(els) >= ARRAY_MIN
    res = fly_ranges(BAGS, els)
    assert [r.source for r in res] == BAGS
    for r in res:
        assert r.errors == [''] * 5
        for el in (45.0, 20.0, 60.0):
            want = reference[(r.source, el)]
            assert abs(r.range_m[els.index(el)] / want - 1.0) < REL, (r.source, el)
    # the longer range at 45 deg than at 20 and 75 deg (the same flights, not copies)
    for r in res:
        assert r.range_m[0] > r.range_m[1] and r.range_m[0] > r.range_m[4]


def test_float_loop_groups_equal_srm_fly(reference):
    """4 firings x 2 elevations = 8 flights: flown SCALAR_MAX samples at a time."""
    res = fly_ranges(BAGS, (45.0, 20.0))
    assert len(BAGS) * 2 < ARRAY_MIN
    for r in res:
        for k, el in enumerate((45.0, 20.0)):
            assert abs(r.range_m[k] / reference[(r.source, el)] - 1.0) < REL


def test_curves_of_other_knots_fly_in_groups_of_their_own(tmp_path: Path):
    """Another block rate, a CSV at 2 kHz with another start and a RASP-like coarse curve."""
    a = load_thrust(BAGS[0])
    b = load_thrust(BAGS[1], rate=500.0)
    csv = tmp_path / 'lab.csv'
    src = load_thrust(BAGS[2])
    t2 = np.arange(0.0, src.t[-1], 5e-4) - 0.0123
    np.savetxt(csv, np.column_stack([t2, np.interp(t2 + 0.0123, src.t, src.F)]), delimiter=',')
    c = load_thrust(csv)
    d = synthetic_thrust(F_mean=40000.0, rate=200.0)
    curves = [a, b, c, d]
    assert sorted(map(sorted, _groups(curves))) == [[0], [1], [2], [3]]
    res = batch_ranges(curves, (45.0,))
    rocket = load_rocket('r127')
    for curve, r in zip(curves, res, strict=True):
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            want = simulate(rocket, curve, elevation_deg=45.0).summary.range
        assert abs(r.range_m[0] / want - 1.0) < REL, curve.source


def test_flights_that_cannot_be_flown_say_why(tmp_path: Path):
    weak = synthetic_thrust(F_mean=300.0, name='weak')
    rocket = load_rocket('r127')
    with pytest.raises(FlightError, match='still on the launch rail'), warnings.catch_warnings():
        warnings.simplefilter('ignore')
        simulate(rocket, weak, elevation_deg=45.0)
    good = synthetic_thrust(F_mean=42000.0)
    res = batch_ranges([weak, good], (45.0, 20.0))
    assert all(math.isnan(v) for v in res[0].range_m)
    err = res[0].errors[0]
    assert err.startswith('thrust ended at t = ') and 'still on the launch rail' in err
    assert res[1].errors == ['', ''] and res[1].range_m[0] > 1000.0
    missing = tmp_path / 'gone.csv'
    out = fly_ranges([str(missing), BAGS[0]], (45.0,))
    assert out[0].errors == [f'{missing}: thrust source not found'] and math.isnan(out[0].range_m[0])
    assert out[1].source == BAGS[0] and out[1].range_m[0] > 1000.0
    with pytest.raises(FlightError, match=r'elevation 95.0 deg outside \(0, 90\)'):
        batch_ranges([good], (95.0,))
    assert batch_ranges([good], ())[0].range_m == []
