"""The batch core's step loop for few samples, in plain floats (``srm fly``, the live node).

:meth:`srm_flight.batch.BatchFlight.advance` runs this loop instead of the array one when
it holds at most :data:`SCALAR_MAX` samples: the same model, tableau, step control, knot
and burnout stepping, events and bookkeeping, written for one sample at a time with
``math`` instead of numpy (numpy's per-call overhead makes a one-column array ~10x slower
than floats). Each sample's trajectory depends on its own inputs only, so running the
samples one after the other is the same computation as running them together; the tests
check that the two loops agree to 1e-9 (only libm and numpy may round a transcendental
function differently, and the solution is a smooth function of such rounding).
Rare events (rail exit, apogee, impact, recording on the output grid) reuse the array
helpers with one-column arrays.
"""

from __future__ import annotations

import bisect
import functools
import math
from typing import TYPE_CHECKING

import numpy as np

from srm_flight.atmosphere import G0, R_EARTH

if TYPE_CHECKING:
    from srm_flight.batch import BatchFlight

__all__ = ['SCALAR_MAX', 'advance_scalar']

#: Largest number of samples integrated by the scalar loop.
SCALAR_MAX = 4


@functools.cache
def _atmosphere_lists() -> tuple[list[float], list[float]]:
    """The ISA tables of the batch core (density kg/m^3, speed of sound m/s) as lists, once."""
    from srm_flight import batch as core

    return core._RHO.tolist(), core._SOUND.tolist()


def _sample_rhs(b: BatchFlight, i: int):
    """Right-hand side of sample ``i`` as a function of floats (mirrors BatchFlight.rhs)."""
    from srm_flight import batch as core

    r = b.rocket
    o = b.options
    inp = b.inp
    m_s = float(inp.m_s[i])
    I_s = float(inp.I_s[i])
    kdrag = float(inp.drag_factor[i])
    cd, sd = float(b._cd[i]), float(b._sd[i])
    e = float(inp.e[i])
    x_s, x_p, k2 = r.x_s, r.x_p, r.k2_p
    S, D, x_ref, x_noz = r.S, r.D, r.aero.x_ref, r.x_nozzle
    alt0 = o.launch_altitude
    gvar = o.gravity_varying
    aero_on, drag_on, lift_on, mom_on = b._aero_on, o.drag, o.lift, o.moments
    wind_on = b._wind_on
    w_s = float(inp.wind[i])
    wh, wf = b._wh.tolist(), b._wf.tolist()
    gust_on = b._gust_on
    kap = b._kappa.tolist()
    gamp = inp.gust_amp[i].tolist()
    gph = inp.gust_phase[i].tolist()
    rho_t, a_t = _atmosphere_lists()
    z0, inv_dz, nz = core._Z0, 1.0 / core._DZ, core._NZ
    m0a, dma, dad = b._m0, b._dm, b._da
    m_hi, a_hi = b._m_hi, b._a_hi
    nm, na = b._nm, b._na
    # the rocket's fine tables as lists, made once when its AeroTables was built (b._tab and
    # b._mq are the same values as arrays): not 3 x 120701 floats converted per flight
    aero = r.aero
    tx, tz, tm = aero._fx, aero._fz, aero._fm
    mq = aero._fine_mq
    use_cstar = b._use_cstar
    k_isp = b._k_isp
    thrust_on = o.thrust and not b.thrust.empty
    scale = float(inp.time_scale[i])
    kt = b.thrust.t.tolist()
    row = int(inp.thrust_row[i])
    Frow = b.thrust.F[row].tolist() if thrust_on else []
    Mrow = b.thrust.mdot[row].tolist() if (thrust_on and b.thrust.mdot is not None) else None

    def interp(x: float, xp: list[float], fp: list[float]) -> float:
        if x <= xp[0]:
            return fp[0]
        if x >= xp[-1]:
            return fp[-1]
        j = bisect.bisect_right(xp, x) - 1
        s = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
        return s * (x - xp[j]) + fp[j]

    def wind(y: float) -> float:
        w = w_s * interp(y, wh, wf)
        if gust_on:
            g = 0.0
            for kk, aa, pp in zip(kap, gamp, gph, strict=True):
                g = g + aa * math.cos(kk * y + pp)
            w = w + g
        return w

    def lookup(tau: float) -> tuple[float, float]:
        """General thrust lookup (BatchThrust.lookup for one row)."""
        if not kt:
            return 0.0, 0.0
        if len(kt) == 1:
            return (Frow[0], (Mrow[0] if Mrow else 0.0)) if tau == kt[0] else (0.0, 0.0)
        j = bisect.bisect_right(kt, tau) - 1
        inside = j >= 0 and tau <= kt[-1]
        j = min(max(j, 0), len(kt) - 2)
        if not inside:
            return 0.0, 0.0
        t0 = kt[j]
        w = (tau - t0) / (kt[j + 1] - t0)
        F = Frow[j] + w * (Frow[j + 1] - Frow[j])
        md = Mrow[j] + w * (Mrow[j + 1] - Mrow[j]) if Mrow is not None else math.nan
        return F, md

    def step_interval(t: float, h: float) -> tuple[float, float, float, float, float]:
        """(tau0, F0, dF, m0, dm) of the knot interval holding [t, t + h] (BatchFlight._step_thrust)."""
        mid = (t + 0.5 * h) * scale
        j = bisect.bisect_right(kt, mid) - 1
        inside = j >= 0 and mid <= kt[-1]
        j = min(max(j, 0), len(kt) - 2)
        tau0 = kt[j]
        dtau = kt[j + 1] - tau0
        F0 = Frow[j]
        dF = (Frow[j + 1] - F0) / dtau
        if not inside:
            F0, dF = 0.0, 0.0
        m0v = dmv = 0.0
        if Mrow is not None:
            m0v = Mrow[j]
            dmv = (Mrow[j + 1] - m0v) / dtau if inside else 0.0
            if not inside:
                m0v = 0.0
        return tau0, F0, dF, m0v, dmv

    def next_knot(t: float) -> float:
        j = bisect.bisect_right(kt, t * scale)
        K = len(kt)
        tk = kt[min(j, K - 1)] / scale if j < K else math.inf
        if tk - t <= 1e-12 * max(1.0, abs(t)):
            j2 = j + 1
            tk = kt[min(j2, K - 1)] / scale if j2 < K else math.inf
        return tk

    def rhs(t: float, Y: list[float], rail: bool, burned: bool, cutoff: float, step) -> tuple:  # noqa: PLR0917
        v, th, ph, om, _x, y, m = Y
        if not thrust_on:
            F = mdot = 0.0
        else:
            if step is not None:
                tau = t * scale
                tau0, F0, dF, m0v, dmv = step
                F = F0 + dF * (tau - tau0)
                msrc = m0v + dmv * (tau - tau0) if Mrow is not None else None
                off = burned
            else:
                F, msrc = lookup(t * scale)
                if Mrow is None:
                    msrc = None
                off = burned or t > cutoff
            if off:
                F = 0.0
            mdot = (0.0 if off else msrc) if (use_cstar and msrc is not None) else F * k_isp
            if m <= m_s:
                mdot = 0.0
        vv = v if v > 1e-9 else 1e-9
        cth, sth = math.cos(th), math.sin(th)
        alt = y + alt0
        if gvar:
            kk = R_EARTH / (R_EARTH + alt)
            g = G0 * kk * kk
        else:
            g = G0
        m_r = m - m_s
        m_r = m_r if m_r > 0.0 else 0.0
        mt = m_s + m_r
        x_cg = (m_s * x_s + m_r * x_p) / mt
        ds = x_s - x_cg
        dp = x_p - x_cg
        inertia = I_s + m_s * ds * ds + m_r * (k2 + dp * dp)
        alpha = ph - th
        va, ce, se, alpha_a = vv, 1.0, 0.0, alpha
        if wind_on:
            w = wind(y if y > 0.0 else 0.0)
            if w != 0.0:
                vax = vv * cth - w
                vay = vv * sth
                va = math.hypot(vax, vay)
                va = va if va > 1e-9 else 1e-9
                ce = (vax * cth + vay * sth) / va
                se = (vay * cth - vax * sth) / va
                alpha_a = alpha - math.atan2(se, ce)
        za = min(max(alt, z0), 86000.0)
        fz = (za - z0) * inv_dz
        iz = min(int(fz), nz - 2)
        wz = fz - iz
        a_s = a_t[iz] + wz * (a_t[iz + 1] - a_t[iz])
        mach = va / a_s
        if aero_on:
            rho = rho_t[iz] + wz * (rho_t[iz + 1] - rho_t[iz])
            sign = -1.0 if alpha_a < 0.0 else 1.0
            fi = (min(max(mach, m0a), m_hi) - m0a) / dma
            fj = min(abs(alpha_a), a_hi) / dad
            ii = min(int(fi), nm - 2)
            jj = min(int(fj), na - 2)
            u = fi - ii
            ww = fj - jj
            k00 = ii * na + jj
            k10 = k00 + na
            u1 = 1.0 - u
            w1 = 1.0 - ww
            w00, w01, w10, w11 = u1 * w1, u1 * ww, u * w1, u * ww
            k01, k11 = k00 + 1, k10 + 1
            cx = w00 * tx[k00] + w01 * tx[k01] + w10 * tx[k10] + w11 * tx[k11]
            cz = (w00 * tz[k00] + w01 * tz[k01] + w10 * tz[k10] + w11 * tz[k11]) * sign
            cm = (w00 * tm[k00] + w01 * tm[k01] + w10 * tm[k10] + w11 * tm[k11]) * sign
            cmq = u1 * mq[ii] + u * mq[ii + 1]
            cx = cx * kdrag
            qS = 0.5 * rho * va * va * S
            drag = qS * cx if drag_on else 0.0
            lift = qS * cz if lift_on else 0.0
        else:
            qS = drag = lift = cx = cz = cm = cmq = 0.0
        if mom_on:
            arm = x_noz - x_cg
            moment = (
                qS * D * (cm + (cz * math.cos(alpha_a) + cx * math.sin(alpha_a)) * (x_cg - x_ref) / D)
                + qS * D * cmq * om * D / (2.0 * va)
                - mdot * arm * arm * om
                - F * (arm * sd + e * cd)
            )
        else:
            moment = 0.0
        ca, sa = math.cos(alpha), math.sin(alpha)
        c_t = ca * cd - sa * sd
        s_t = sa * cd + ca * sd
        dv = (F * c_t - drag * ce - lift * se) / m - g * sth
        if rail:
            if v <= 0.0 and dv < 0.0:
                dv = 0.0
            return [dv, 0.0, 0.0, 0.0, v * cth, v * sth, -mdot], alpha_a, mach
        return (
            [
                dv,
                ((F * s_t - drag * se + lift * ce) / m - g * cth) / vv,
                om,
                moment / inertia,
                vv * cth,
                vv * sth,
                -mdot,
            ],
            alpha_a,
            mach,
        )

    return rhs, step_interval, next_knot, thrust_on and len(kt) > 1


def _hermite_peak(a0: float, a1: float, hd0: float, hd1: float) -> tuple[float, float]:
    """Scalar :func:`srm_flight.batch._hermite_peak`."""
    dlt = a0 - a1
    A = 6.0 * dlt + 3.0 * hd0 + 3.0 * hd1
    B = -6.0 * dlt - 4.0 * hd0 - 2.0 * hd1
    C = hd0
    disc = B * B - 4.0 * A * C
    sq = math.sqrt(max(disc, 0.0))
    if abs(A) < 1e-12 * (abs(B) + abs(C) + 1e-300):
        roots = (-C / B if B != 0.0 else math.nan, math.nan)
    else:
        roots = ((-B + sq) / (2.0 * A), (-B - sq) / (2.0 * A))
    peak, where = 0.0, 1.0
    for r in roots:
        if disc >= 0.0 and math.isfinite(r) and 0.0 < r < 1.0:
            h00 = 2 * r**3 - 3 * r**2 + 1
            h10 = r**3 - 2 * r**2 + r
            h01 = -2 * r**3 + 3 * r**2
            h11 = r**3 - r**2
            val = abs(h00 * a0 + h10 * hd0 + h01 * a1 + h11 * hd1)
            if val > peak:
                peak, where = val, r
    return peak, where


def _record(  # noqa: PLR0917 - the step's pieces
    b: BatchFlight, i: int, t_old: float, t_new: float, Y_old: list[float], K: list, h: float
) -> None:
    """Grid points of the step (t_old, t_new] on the dense output (as BatchFlight._record_grid)."""
    from srm_flight import batch as core

    rec = b.record
    f = int(rec.filled[i])
    upto = int(np.searchsorted(rec.grid, t_new, side='right'))
    if upto <= f:
        return
    theta = np.clip((rec.grid[f:upto] - t_old) / h, 0.0, 1.0)
    powers = np.stack((theta, theta * theta, theta**3, theta**4))
    coef = core._P @ powers  # (7 stages, G)
    Km = np.array(K)  # (7 stages, 7 components)
    rec.Y[i, :, f:upto] = np.array(Y_old)[:, None] + h * (Km.T @ coef)
    rec.filled[i] = upto


def _col(x: list[float]) -> np.ndarray:
    return np.array(x, float)[:, None]


def advance_scalar(b: BatchFlight, t_end_a: np.ndarray, t_max: float) -> None:
    """The step loop of :meth:`BatchFlight.advance` for each running sample in turn."""
    from srm_flight import batch as core

    A, Bc, C, E = core._A, core._B, core._C, core._E
    A_rows = [[float(A[s, j]) for j in range(s)] for s in range(core._N_STAGES)]
    Bl = [float(x) for x in Bc]
    Cl = [float(x) for x in C]
    El = [float(x) for x in E]
    rtol = b.rtol
    atol = [float(x) for x in b.atol[:, 0]]
    L = b.rocket.rail_length
    for i in range(b.n):
        if b.status[i] != core.RUNNING or not (b.t[i] < t_end_a[i]):
            continue
        rhs, step_interval, next_knot, knots = _sample_rhs(b, i)
        knots = knots and bool(b.knot_steps[i])
        ci = np.array([i])
        t = float(b.t[i])
        Y = b.Y[:, i].tolist()
        h_prop = float(b.h[i])
        t_end = float(t_end_a[i])
        K1 = b.K1[:, i].tolist()
        while b.status[i] == core.RUNNING and t < t_end:
            rail = bool(b.on_rail[i])
            burned = bool(b.burned[i])
            cutoff = float(b.cutoff[i])
            tol = 1e-12 * max(1.0, abs(t))
            if t_end - t <= tol:  # already there but for rounding (live chunks): no step
                t = t_end
                break
            if not burned and 0.0 < cutoff - t <= tol:  # burnout declared a rounding error ahead
                b.t[i] = t
                b.Y[:, i] = Y
                b.cutoff[i] = t
                b._burnout(i)
                continue
            if b.need_k1[i]:
                K1, _, _ = rhs(t, Y, rail, burned, cutoff, None)
                b.need_k1[i] = False
                if math.isnan(h_prop):
                    b.h[i] = math.nan
                    h_prop = float(b._initial_step(np.array([t]), _col(Y), _col(K1), ci)[0])
            h = h_prop
            to_cut = cutoff - t if (not burned and cutoff > t) else math.inf
            hit_cut = to_cut <= h
            if hit_cut:
                h = to_cut
            if knots and not burned:
                to_knot = next_knot(t) - t
                h = min(h, to_knot)
            to_end = t_end - t
            hit_end = to_end <= h
            h = min(h, to_end)
            hit_cut = hit_cut and h == to_cut
            if h < 1e-12 * max(1.0, abs(t)):
                b.status[i] = core.STEP_FAILED
                break
            t_new = cutoff if hit_cut else (t_end if hit_end else t + h)
            st = step_interval(t, h) if knots else None
            K = [K1]
            for s in range(1, core._N_STAGES):
                ar = A_rows[s]
                Ys = []
                for q in range(7):
                    dy = ar[0] * K[0][q]
                    for j in range(1, s):
                        dy = dy + ar[j] * K[j][q]
                    Ys.append(Y[q] + h * dy)
                f, _, _ = rhs(min(t + Cl[s] * h, t_new), Ys, rail, burned, cutoff, st)
                K.append(f)
            Yn = []
            for q in range(7):
                dy = Bl[0] * K[0][q]
                for j in range(1, core._N_STAGES):
                    dy = dy + Bl[j] * K[j][q]
                Yn.append(Y[q] + h * dy)
            f_new, alpha_new, mach_new = rhs(t_new, Yn, rail, burned, cutoff, st)
            K.append(f_new)
            ssum = 0.0
            for q in range(7):
                ev = El[0] * K[0][q]
                for j in range(1, 7):
                    ev = ev + El[j] * K[j][q]
                ev = h * ev
                sc = atol[q] + max(abs(Y[q]), abs(Yn[q])) * rtol
                r_ = ev / sc
                ssum = ssum + r_ * r_
            err = math.sqrt(ssum / 7.0)
            if err == 0.0:
                factor = core._MAX_FACTOR
            else:
                factor = min(core._MAX_FACTOR, core._SAFETY * max(err, 1e-300) ** core._ERR_EXP)
            if not err < 1.0:
                h_prop = h * max(core._MIN_FACTOR, min(factor, 1.0))
                continue
            grow = max(factor, core._MIN_FACTOR)
            h_prop = max(h_prop, h * grow) if (hit_cut or hit_end) else h * grow
            b.steps[i] += 1
            t_old, Y_old = t, Y
            ex = rail and math.hypot(Yn[4], Yn[5]) - L >= 0.0
            free = not rail
            imp = free and Yn[5] <= 0.0 and Y_old[5] > 0.0
            apo = free and math.isnan(b.ev_apo_t[i]) and Yn[1] <= 0.0 and Y_old[1] > 0.0
            theta_end = 1.0
            if ex or imp or apo:
                Yo_c = _col(Y_old)
                Kc = [_col(k) for k in K]
                hc = np.array([h])
                if ex:
                    theta_end = float(b._locate(Yo_c, Kc, hc, lambda Z: np.hypot(Z[4], Z[5]) - L)[0])
                if imp:
                    theta_end = float(b._locate(Yo_c, Kc, hc, lambda Z: -Z[5])[0])
                if apo:
                    th_a = b._locate(Yo_c, Kc, hc, lambda Z: -Z[1])
                    th_a = np.minimum(th_a, theta_end)
                    Ya = b._dense(Yo_c, Kc, hc, th_a)
                    b.ev_apo_t[i] = t_old + float(th_a[0]) * h
                    b.ev_apo_y[i] = Ya[5, 0]
                    b.y_max[i] = max(b.y_max[i], Ya[5, 0])
                    b._extra(i, b.ev_apo_t[i], Ya[:, 0], 'apogee')
                if ex or imp:
                    Yt = b._dense(Yo_c, Kc, hc, np.array([theta_end]))
                    Yn = Yt[:, 0].tolist()
                    t_new = t_old + theta_end * h
            rec = b.record
            if rec is not None and len(rec.grid) and i < b.n_rec:
                f_i = int(rec.filled[i])
                if f_i < len(rec.grid) and rec.grid[f_i] <= t_new:
                    _record(b, i, t_old, t_new, Y_old, K, h)
            t, Y, K1 = t_new, Yn, f_new
            b.t[i] = t
            b.Y[:, i] = Y
            trunc = ex or imp
            if free and not trunc:
                aa = abs(alpha_new)
                a0 = b.alpha_last[i]
                hd0 = h * (K[0][2] - K[0][1])
                hd1 = h * (f_new[2] - f_new[1])
                tpk = t_new
                if hd0 * hd1 <= 0.0 and math.isfinite(a0):
                    peak, t_in = _hermite_peak(a0, alpha_new, hd0, hd1)
                    if peak > aa:
                        aa = peak
                        tpk = t_old + t_in * h
                if aa > b.max_alpha[i]:
                    b.max_alpha[i] = aa
                    b.max_alpha_t[i] = tpk
                b.alpha_last[i] = alpha_new
                if b._aero_on and (mach_new > b._m_hi or mach_new < b._m0 or aa > b._a_hi):
                    b._check_table(np.array([mach_new]), np.array([aa]))
            b.y_max[i] = max(b.y_max[i], Y[5])
            if rec is not None and rec.extra_t and not trunc and (hit_cut or hit_end):
                b._extra(i, t, np.array(Y))
            if ex:
                b.on_rail[i] = False
                b.Y[3, i] += b.inp.tipoff[i]
                Y = b.Y[:, i].tolist()
                b.need_k1[i] = True
                b.ev_rail_t[i] = t
                b.alpha_last[i] = float(b.incidence(b.Y[:, i : i + 1], ci)[0])
                b.ev_rail_v[i] = Yn[0]
                b._extra(i, t, b.Y[:, i], 'rail_exit')
            if imp:
                b.status[i] = core.IMPACT
                b.ev_imp_t[i] = t
                b.ev_imp_x[i] = Yn[4]
                b.ev_imp_v[i] = Yn[0]
                b._extra(i, t, np.array(Yn), 'impact', phase=3)
            if hit_cut and not trunc and not b.burned[i]:
                b._burnout(i)
        b.t[i] = t
        b.Y[:, i] = Y
        b.h[i] = h_prop
        b.K1[:, i] = K1
    late = (b.status == core.RUNNING) & (b.t >= t_max)
    b.status[late] = core.NO_IMPACT
