"""The initial critical period of the trajectory and the pitching-oscillation period.

The paper's conclusions note "a trajectory initial critical period, its duration in our
study case being smaller than the pitching oscillations period", and that the burning
time must be longer than it. Here both are measured from the dynamics of the flight
itself:

* a *probe* copy of the flight receives a small disturbance at rail exit, a pitch rate
  :data:`PROBE_TIPOFF` (rad/s, as a launcher tip-off); ``dalpha(t) = (alpha_probe -
  alpha) / PROBE_TIPOFF`` is the incidence response to a unit disturbance (s);
* the **initial critical period** ``T_c`` is the time from rail exit until the envelope of
  that response (``max over t' >= t of |dalpha(t')|``) has decayed to
  :data:`DECAY_FACTOR` (1/e) of its peak: while it lasts, a disturbance still drives the
  incidence and so deflects the flight path; after it the rocket has "forgotten" it;
* the **pitching-oscillation period** ``T_p`` is the first full cycle of ``dalpha``
  (from its first zero crossing to its third); NaN if it does not oscillate (overdamped)
  within the window.

The probe is integrated in the same batch as the flight (same core, its own steps), so
the flight itself is unchanged by it. The burning time "exceeds the critical period" when
``t_burnout - t_rail_exit > T_c`` (powered flight lasts past it).
This module never imports rclpy.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

__all__ = ['DECAY_FACTOR', 'PROBE_TIPOFF', 'PROBE_WINDOW', 'CriticalPeriod', 'critical_period']

#: Disturbance given to the probe flight at rail exit: pitch rate, rad/s (small: linear response).
PROBE_TIPOFF = 0.05
#: The critical period ends when the response envelope has fallen to this fraction of its peak.
DECAY_FACTOR = 1.0 / math.e
#: The probe flies this long after ignition, s.
PROBE_WINDOW = 10.0


@dataclass(frozen=True, slots=True)
class CriticalPeriod:
    """Initial critical period and pitch period of one flight.

    Attributes
    ----------
    critical_period : float
        From rail exit until the incidence response to a unit disturbance has decayed to
        ``DECAY_FACTOR`` of its peak, s.
    pitch_period : float
        First full cycle of that response, s (NaN: no oscillation in the window).
    peak_response : float
        Peak of ``|dalpha|`` per unit tip-off rate, rad per rad/s (= s).
    burn_after_exit : float
        Powered flight after rail exit, s.
    """

    critical_period: float
    pitch_period: float
    peak_response: float
    burn_after_exit: float

    @property
    def burn_exceeds(self) -> bool:
        """The burning time outlasts the critical period (the paper's recommendation)."""
        return bool(self.burn_after_exit > self.critical_period)


def critical_period(
    t: np.ndarray,
    alpha: np.ndarray,
    alpha_probe: np.ndarray,
    *,
    t_exit: float,
    t_burnout: float,
    tipoff: float = PROBE_TIPOFF,
    factor: float = DECAY_FACTOR,
) -> CriticalPeriod:
    """Critical and pitch periods from a flight and its probe sampled on the same times.

    Parameters
    ----------
    t : ndarray
        Times, s (increasing).
    alpha, alpha_probe : ndarray
        Incidence of the flight and of the probe, rad, at ``t``.
    t_exit, t_burnout : float
        Rail exit and burnout times of the flight, s.
    tipoff : float
        Disturbance of the probe, rad/s.
    factor : float
        Decay fraction ending the critical period.
    """
    sel = (t >= t_exit) & np.isfinite(alpha_probe) & np.isfinite(alpha)
    tt = t[sel]
    burn = float(t_burnout - t_exit) if math.isfinite(t_burnout) else math.nan
    if len(tt) < 4:
        return CriticalPeriod(math.nan, math.nan, math.nan, burn)
    d = (alpha_probe[sel] - alpha[sel]) / tipoff
    mag = np.abs(d)
    env = np.maximum.accumulate(mag[::-1])[::-1]
    peak = float(mag.max())
    below = np.flatnonzero(env <= factor * peak)
    t_c = float(tt[below[0]] - t_exit) if len(below) else math.nan
    sgn = np.sign(d)
    nz = np.flatnonzero(sgn != 0)
    cross = []
    for a, b in itertools.pairwise(nz):
        if sgn[a] != sgn[b]:
            # linear interpolation of the zero between the samples
            ta, tb, da, db = tt[a], tt[b], d[a], d[b]
            cross.append(ta + (tb - ta) * da / (da - db))
    t_p = float(cross[2] - cross[0]) if len(cross) >= 3 else math.nan
    return CriticalPeriod(t_c, t_p, peak, burn)
