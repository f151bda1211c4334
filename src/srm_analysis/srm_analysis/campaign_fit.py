"""Temperature sensitivity of a propellant from the plateau pressures of a campaign.

Firings are grouped by motor and propellant (never fitted across motors). For one group,
with the plateau pressure ``p`` (Pa) of each firing at grain temperature ``T_i`` (K) and
initial ``Kn``:

* **pi_K** = (d ln p / d T_i) at constant Kn, 1/K: the least-squares slope of ``ln p`` on
  ``T_i`` (with ``ln Kn`` as a second regressor when the group spans several Kn);
* **sigma_p** (burning rate) from the quasi-steady mass balance. The textbook balance
  ``p^(1-n) = Kn a(T_i) rho_p c*``, ``a = a_ref exp(sigma_p (T_i - T_ref))``, gives
  ``sigma_p = (1 - n) pi_K`` (``sigma_p_textbook``). The plateau of the motor (and of the
  synthetic firings, :func:`srm_stand.ballistics.equilibrium_pressure`) also fills the
  volume the burned propellant leaves with gas:
  ``p^(1-n) = Kn a(T_i) c* (rho_p - p / (R T)_eff)``, ``(R T)_eff = (Gamma c*)^2``. Then
  ``(1-n) ln p - ln(1 - p / (rho_p (R T)_eff)) = const + ln Kn + sigma_p T_i`` exactly, and
  ``sigma_p`` is the slope of that left-hand side (``sigma_p``, the headline value;
  ``sigma_p = (1 - n + eps) pi_K`` with ``eps = rho_g / (rho_p - rho_g)``, about 0.7 % of
  ``rho_p`` at 10 MPa, so the textbook value is about 1.2 % low);
* **n**: the propellant file's ``burning_rate.n``, or, when the group spans at least two Kn,
  fitted: the coefficient of ``ln Kn + ln(1 - p/(rho_p (R T)_eff))`` in the regression of
  ``ln p`` is ``1 / (1 - n)``.

Confidence intervals: 95 %, Student t with the residual degrees of freedom (delta method
for ratios). With fewer than 3 distinct grain temperatures the fit gives no interval and
says so; with one temperature, no fit. The result is compared with the paper's sigma_p
(section I.2: 0.00365 1/K for DBP-01, 0.0028 1/K for DBP-02) and the propellant file's.

The action time follows ``t_a ~ web / r_b ~ exp(-pi_K T_i)`` at constant Kn; its own fit
``ln t_a = c + s T_i`` is given next to ``-pi_K`` as a consistency check.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    'PAPER_SIGMA_P',
    'SensitivityFit',
    'fit_group',
    'fit_sensitivity',
    'usable_for_fit',
]

#: sigma_p of the paper (section I.2), 1/K, by propellant data-file stem.
PAPER_SIGMA_P = {'dbp01': 0.00365, 'dbp02': 0.0028}
_NAN = float('nan')
_CONFIDENCE = 0.95


@dataclass
class SensitivityFit:
    """Temperature sensitivity of one motor + propellant group (SI units, 1/K)."""

    motor: str
    propellant: str
    firings: int
    temperatures: list[float]
    kn_values: list[float]
    pi_K: float = _NAN
    pi_K_ci: float = _NAN
    """Half-width of the 95 % interval (NaN: no interval)."""
    n: float = _NAN
    n_ci: float = _NAN
    n_source: str = ''
    """'propellant file', 'fitted' or '' (unknown)."""
    sigma_p: float = _NAN
    sigma_p_ci: float = _NAN
    sigma_p_textbook: float = _NAN
    sigma_p_textbook_ci: float = _NAN
    sigma_p_file: float = _NAN
    sigma_p_paper: float = _NAN
    deviation_file: float = _NAN
    """sigma_p / sigma_p_file - 1."""
    deviation_paper: float = _NAN
    gas_density: bool = False
    """The gas-density term was used for sigma_p (the propellant's rho_p and c* known)."""
    interval: bool = False
    T_ref: float = _NAN
    p_ref: float = _NAN
    """Fitted plateau pressure at T_ref and the group's first Kn, Pa."""
    action_slope: float = _NAN
    action_slope_ci: float = _NAN
    t_a_ref: float = _NAN
    """Fitted action time at T_ref, s."""
    residual_rms: float = _NAN
    """RMS of the ln p residuals (relative scatter of the plateau)."""
    message: str = ''
    members: list[str] = field(default_factory=list)

    def plateau_law(self, T: np.ndarray) -> np.ndarray:
        """Fitted plateau pressure (Pa) at grain temperatures ``T`` (K), first Kn of the group."""
        return self.p_ref * np.exp(self.pi_K * (np.asarray(T, dtype=float) - self.T_ref))

    def action_law(self, T: np.ndarray) -> np.ndarray:
        """Fitted action time (s) at grain temperatures ``T`` (K)."""
        return self.t_a_ref * np.exp(self.action_slope * (np.asarray(T, dtype=float) - self.T_ref))

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return asdict(self)


def _t_quantile(df: int) -> float:
    import scipy.stats

    return float(scipy.stats.t.ppf(0.5 + _CONFIDENCE / 2.0, df))


def _ols(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, int, float]:
    """Coefficients, their covariance, residual degrees of freedom and residual RMS."""
    beta, *_ = np.linalg.lstsq(X, y, rcond=None)
    resid = y - X @ beta
    df = X.shape[0] - X.shape[1]
    s2 = float(resid @ resid) / df if df > 0 else _NAN
    try:
        cov = s2 * np.linalg.inv(X.T @ X)
    except np.linalg.LinAlgError:
        cov = np.full((X.shape[1], X.shape[1]), _NAN)
    return beta, cov, df, float(np.sqrt(np.mean(resid * resid)))


def _propellant(name: str) -> tuple[Any, str]:
    """(srm_stand.ballistics.Propellant or None, note)."""
    from srm_stand import ballistics
    from srm_stand.errors import SrmStandError

    try:
        return ballistics.load_propellant(name), ''
    except SrmStandError as exc:
        return None, f'propellant file not available ({exc})'


def usable_for_fit(row: dict[str, Any]) -> str:
    """Why a campaign row cannot enter the sensitivity fit ('' if it can)."""
    if row.get('status') != 'ok':
        return f'{row.get("status")}: {row.get("reason", "")}'
    if row.get('verify') not in ('ok', 'partial', ''):
        return f'verification: {row.get("verify")} ({row.get("verify_detail", "")})'
    if not row.get('motor') or not row.get('propellant'):
        return 'motor or propellant unknown (no /stand/firing)'
    if not math.isfinite(float(row.get('grain_temperature', _NAN))):
        return 'grain temperature unknown'
    p = float(row.get('plateau_pressure', _NAN))
    if not (math.isfinite(p) and p > 0):
        return 'no plateau pressure (no steady part)'
    return ''


def fit_group(
    motor: str, propellant: str, rows: Sequence[dict[str, Any]], *, T_ref: float | None = None
) -> SensitivityFit:
    """Fit pi_K, n and sigma_p for one group of usable rows (same motor and propellant).

    ``T_ref``: reference temperature of the laws (default: the propellant file's ``T_ref``,
    else the group's mean temperature).
    """
    T = np.array([float(r['grain_temperature']) for r in rows])
    p = np.array([float(r['plateau_pressure']) for r in rows])
    kn_raw = np.array([float(r.get('kn', _NAN)) for r in rows])
    ta = np.array([float(r.get('action_time', _NAN)) for r in rows])
    temps = sorted({round(float(v), 6) for v in T})
    kn_known = np.isfinite(kn_raw)
    kns = sorted({round(float(v), 6) for v in kn_raw[kn_known]})
    fit = SensitivityFit(
        motor=motor,
        propellant=propellant,
        firings=len(rows),
        temperatures=temps,
        kn_values=kns,
        members=[str(r.get('name', r.get('bag', ''))) for r in rows],
    )
    prop, prop_note = _propellant(propellant)
    stem = Path(prop.path).stem if prop is not None else Path(propellant).stem
    fit.sigma_p_paper = PAPER_SIGMA_P.get(stem.lower(), _NAN)
    if prop is not None:
        fit.sigma_p_file = prop.sigma_p
    fit.T_ref = float(T_ref if T_ref is not None else (prop.T_ref if prop is not None else np.mean(T)))
    notes: list[str] = [prop_note] if prop_note else []
    if len(temps) < 2:
        fit.message = '; '.join(
            [*notes, f'cannot fit: {len(temps)} grain temperature(s) (needs at least 2, 3 for an interval)']
        )
        return fit
    several_kn = len(kns) >= 2
    if several_kn and not kn_known.all():
        notes.append('Kn unknown for some firings: fitted at constant Kn')
        several_kn = False
    fit.interval = len(temps) >= 3
    lnp = np.log(p)
    x = T - fit.T_ref
    ones = np.ones_like(x)
    # gas-density term ln(1 - p / (rho_p (R T)_eff)); 0 (textbook) without the propellant file
    if prop is not None:
        rt_eff = (prop.vandenkerckhove * prop.c_star) ** 2
        g = np.log1p(-p / (prop.density * rt_eff))
        fit.gas_density = True
    else:
        g = np.zeros_like(p)
        notes.append('gas-density term not applied (propellant file not available)')
    lnkn = np.log(kn_raw / kns[0]) if several_kn else np.zeros_like(p)
    # 1) raw pi_K at constant Kn (and the textbook n from the Kn coefficient when fitted)
    X = np.column_stack([ones, x, lnkn]) if several_kn else np.column_stack([ones, x])
    if X.shape[0] <= X.shape[1]:
        fit.interval = False
    beta, cov, df, rms = _ols(X, lnp)
    tq = _t_quantile(df) if fit.interval and df > 0 else _NAN
    fit.pi_K = float(beta[1])
    fit.pi_K_ci = float(tq * math.sqrt(cov[1, 1])) if fit.interval else _NAN
    fit.residual_rms = rms
    fit.p_ref = float(math.exp(beta[0]))
    if several_kn:
        b_raw, v_b_raw, c_pb = float(beta[2]), float(cov[2, 2]), float(cov[1, 2])
        n_raw = 1.0 - 1.0 / b_raw
        # sigma_textbook = (1 - n_raw) pi = pi / b  (delta method)
        sig_tb = fit.pi_K / b_raw
        var_tb = cov[1, 1] / b_raw**2 + fit.pi_K**2 * v_b_raw / b_raw**4 - 2 * fit.pi_K * c_pb / b_raw**3
    else:
        n_raw = prop.n if prop is not None else _NAN
        sig_tb = (1.0 - n_raw) * fit.pi_K
        var_tb = (1.0 - n_raw) ** 2 * cov[1, 1]
    fit.sigma_p_textbook = float(sig_tb)
    fit.sigma_p_textbook_ci = float(tq * math.sqrt(var_tb)) if fit.interval and var_tb >= 0 else _NAN
    # 2) sigma_p with the gas-density term
    if several_kn:
        Xg = np.column_stack([ones, x, lnkn + g])
        bg, cg, _, _ = _ols(Xg, lnp)
        b = float(bg[2])
        fit.n = 1.0 - 1.0 / b
        fit.n_source = 'fitted'
        fit.n_ci = float(tq * math.sqrt(cg[2, 2]) / b**2) if fit.interval else _NAN
        fit.sigma_p = float(bg[1] / b)
        var = cg[1, 1] / b**2 + bg[1] ** 2 * cg[2, 2] / b**4 - 2 * bg[1] * cg[1, 2] / b**3
        fit.sigma_p_ci = float(tq * math.sqrt(var)) if fit.interval and var >= 0 else _NAN
    elif prop is not None:
        fit.n = prop.n
        fit.n_source = 'propellant file'
        y = (1.0 - prop.n) * lnp - g
        bg, cg, _, _ = _ols(np.column_stack([ones, x]), y)
        fit.sigma_p = float(bg[1])
        fit.sigma_p_ci = float(tq * math.sqrt(cg[1, 1])) if fit.interval else _NAN
    else:
        notes.append('n unknown (no propellant file, one Kn): sigma_p not given, only pi_K')
    if math.isfinite(fit.sigma_p_file) and math.isfinite(fit.sigma_p):
        fit.deviation_file = fit.sigma_p / fit.sigma_p_file - 1.0
    if math.isfinite(fit.sigma_p_paper) and math.isfinite(fit.sigma_p):
        fit.deviation_paper = fit.sigma_p / fit.sigma_p_paper - 1.0
    # 3) action time law
    ok = np.isfinite(ta) & (ta > 0)
    if len({round(float(v), 6) for v in T[ok]}) >= 2:
        cols = [ones[ok], x[ok], lnkn[ok]] if several_kn else [ones[ok], x[ok]]
        Xa = np.column_stack(cols)
        ba, ca, dfa, _ = _ols(Xa, np.log(ta[ok]))
        fit.action_slope = float(ba[1])
        fit.t_a_ref = float(math.exp(ba[0]))
        if fit.interval and dfa > 0:
            fit.action_slope_ci = float(_t_quantile(dfa) * math.sqrt(ca[1, 1]))
    if not fit.interval:
        notes.append(
            f'no confidence interval: {len(temps)} grain temperatures (an interval needs at least 3)'
        )
    fit.message = '; '.join(notes)
    return fit


def fit_sensitivity(
    rows: Iterable[dict[str, Any]],
) -> tuple[list[SensitivityFit], list[tuple[str, str]]]:
    """Group usable rows by (motor, propellant) and fit each group.

    Returns the fits (sorted by motor, propellant) and the excluded firings as
    ``(name, reason)``. A firing whose pressure samples are identical to an earlier one's
    (``fingerprint``: e.g. a recorder run of a replayed bag) is excluded as a duplicate.
    """
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    excluded: list[tuple[str, str]] = []
    seen: dict[str, str] = {}
    for r in sorted(rows, key=lambda r: str(r.get('bag', ''))):
        name = str(r.get('name', r.get('bag', '')))
        why = usable_for_fit(r)
        fp = r.get('fingerprint')
        if not why and fp and fp in seen:
            why = f'duplicate of {seen[fp]} (identical pressure samples)'
        if why:
            excluded.append((name, why))
            continue
        if fp:
            seen[fp] = name
        groups.setdefault((str(r['motor']), str(r['propellant'])), []).append(r)
    fits = [fit_group(m, p, g) for (m, p), g in sorted(groups.items())]
    return fits, excluded
