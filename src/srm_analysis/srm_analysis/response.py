"""QSHOD pressure-coupled response of a homogeneous propellant (paper section I.3, eqs. 1-21).

The model: quasi-steady gas phase and surface, unsteady heat conduction in a homogeneous,
non-reacting condensed phase (eq. 1-5), Arrhenius surface pyrolysis (eq. 13). All
functions are pure numpy, vectorised over arrays of the dimensionless frequency
``Omega = omega alpha_p / r_b^2`` and broadcast over the property arguments, so that a
parametric sweep is one call. Nothing here imports rclpy.

Notation (the paper's):

- ``lam``     lambda(Omega), eq. 6: root of lambda (lambda - 1) = i Omega with Re >= 1/2
- ``E``       E_s / (R T_s), dimensionless activation energy (below eq. 14)
- ``A``       (1 - T_i/T_s) E, eq. 18
- ``H``       Q_s / (c (T_s - T_i)), eq. 18 (Denison-Baum's B when n_s = 0)
- ``R_lin``   linear response (m'_s/m_s)/(p'/p), eq. 19
- ``R_nl``    nonlinear response, eqs. 20-21, with ``p_ratio`` = p'/p_mean

Sign convention: fluctuations vary as exp(i omega t) (eq. 3), so a response with a
positive real part adds energy to an acoustic wave (pressure-coupled driving).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from srm_analysis.errors import ResponseInputError, SingularActivationEnergyError

__all__ = [
    'ResponseParameters',
    'ResponseResult',
    'denison_baum_response',
    'eigenvalue',
    'intrinsic_modes',
    'intrinsic_stability_limit',
    'linear_response',
    'nonlinear_response',
    'response',
    'response_parameters',
    'surface_temperature_fluctuation',
    'surface_temperature_fluctuation_exact',
]


# --------------------------------------------------------------------------- validation

def _positive(name: str, value: ArrayLike) -> NDArray[np.float64]:
    arr = np.asarray(value, dtype=np.float64)
    # min/max instead of isfinite/all/any: called ~10 times per live status hop
    if arr.size and not (arr.min() > 0.0 and arr.max() < math.inf):  # NaN fails both
        raise ResponseInputError(f'{name} must be positive and finite, got {_show(arr)}')
    return arr


def _finite(name: str, value: ArrayLike) -> NDArray[np.float64]:
    arr = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise ResponseInputError(f'{name} must be finite, got {_show(arr)}')
    return arr


def _show(arr: NDArray[np.float64]) -> str:
    if arr.ndim == 0:
        return repr(float(arr))
    bad = arr[~np.isfinite(arr) | (arr <= 0.0)] if arr.size else arr
    return f'{float(bad.flat[0]) if bad.size else float(arr.flat[0])!r} (array of {arr.size})'


def _omega(Omega: ArrayLike) -> NDArray[np.float64]:
    arr = np.asarray(Omega, dtype=np.float64)
    # one pass instead of isfinite + comparison: min catches negatives, sum catches NaN/inf
    if arr.size and not (np.isfinite(arr.sum()) and arr.min() >= 0.0):
        bad = arr[~(np.isfinite(arr) & (arr >= 0.0))]
        raise ResponseInputError(
            f'Omega (dimensionless frequency) must be finite and >= 0, got {float(bad.flat[0])!r}')
    return arr


def _check_e(E: NDArray[np.float64]) -> None:
    if np.any(E <= 2.0):
        raise SingularActivationEnergyError(
            f'E = E_s/(R T_s) = {float(np.min(E)):.4g} <= 2: eq. 15 is singular '
            '(raise E_s/R or lower T_s)')


def _p_ratio(p_ratio: ArrayLike) -> NDArray[np.float64]:
    arr = np.asarray(p_ratio, dtype=np.float64)
    if not np.all(np.isfinite(arr)) or np.any(arr < 0.0) or np.any(arr >= 1.0):
        raise ResponseInputError(f"p_ratio (p'/p_mean) must be in [0, 1), got {_show(arr)}")
    return arr


# --------------------------------------------------------------------------- eq. 6, 18

def eigenvalue(Omega: ArrayLike) -> NDArray[np.complex128]:
    """Eigenvalue lambda(Omega) of the condensed-phase thermal wave, eq. 6.

    The root of ``lambda (lambda - 1) = i Omega`` with ``Re(lambda) >= 1/2``, i.e.
    ``lambda = (1 + sqrt(1 + 4 i Omega)) / 2`` on the principal branch; its real part is
    the paper's ``lambda_r = (1 + [((1 + 16 Omega^2)^(1/2) + 1) / 2]^(1/2)) / 2``.

    Parameters
    ----------
    Omega : array_like
        Dimensionless frequency ``omega alpha_p / r_b^2`` (>= 0).

    Returns
    -------
    ndarray of complex
        lambda, same shape as ``Omega``; lambda = 1 at Omega = 0.
    """
    Om = _omega(Omega)
    return _lam(Om)


def _lam(Om: NDArray[np.float64]) -> NDArray[np.complex128]:
    z = np.empty(Om.shape, dtype=np.complex128)
    z.real = 1.0
    z.imag = 4.0 * Om
    np.sqrt(z, out=z)
    z += 1.0
    z *= 0.5
    return z


@dataclass(frozen=True)
class ResponseParameters:
    """Dimensionless groups of eq. 18 (each a float or an array)."""

    A: NDArray[np.float64]
    """(1 - T_i/T_s) E, eq. 18."""
    H: NDArray[np.float64]
    """Q_s / (c (T_s - T_i)), eq. 18."""
    E: NDArray[np.float64]
    """E_s / (R T_s), below eq. 14."""


def response_parameters(*, T_s: ArrayLike, T_i: ArrayLike, E_s_R: ArrayLike, Q_s: ArrayLike,
                        c: ArrayLike) -> ResponseParameters:
    """E, A and H of eq. 18 from the surface and propellant properties.

    Parameters
    ----------
    T_s : array_like
        Mean burning-surface temperature, K.
    T_i : array_like
        Initial (grain) temperature, K; must be below ``T_s``.
    E_s_R : array_like
        Activation temperature of the surface pyrolysis E_s / R, K (eq. 13).
    Q_s : array_like
        Heat released at the surface per unit mass, J/kg (> 0, exothermic, as for DB).
    c : array_like
        Specific heat of the condensed phase, J/(kg K).

    Raises
    ------
    ResponseInputError
        A property is non-positive or not finite, or ``T_s <= T_i``.
    """
    T_s = _positive('T_s (surface temperature, K)', T_s)
    T_i = _positive('T_i (grain temperature, K)', T_i)
    E_s_R = _positive('E_s/R (activation temperature, K)', E_s_R)
    Q_s = _positive('Q_s (surface heat release, J/kg)', Q_s)
    c = _positive('c (specific heat, J/(kg K))', c)
    dT = T_s - T_i
    if np.any(dT <= 0.0):
        raise ResponseInputError(
            f'T_s must exceed T_i (T_s = {float(np.min(T_s)):.6g} K, T_i = {float(np.max(T_i)):.6g} K)')
    E = E_s_R / T_s
    return ResponseParameters(A=dT / T_s * E, H=Q_s / (c * dT), E=E)


# --------------------------------------------------------------------------- eq. 19-21

def linear_response(*, Omega: ArrayLike, A: ArrayLike, H: ArrayLike, n: ArrayLike,
                    n_s: ArrayLike = 0.0) -> NDArray[np.complex128]:
    """Linear pressure-coupled response R_lin, eq. 19.

    ``R_lin = (n A H + (lambda - 1) n_s) / (lambda + A/lambda - (A + 1) + A H)``.

    Parameters
    ----------
    Omega : array_like
        Dimensionless frequency (>= 0).
    A, H : array_like
        Groups of eq. 18 (> 0).
    n : array_like
        Steady burning-rate pressure exponent.
    n_s : array_like, optional
        Pressure exponent of the pyrolysis law, eq. 13.

    Returns
    -------
    ndarray of complex
        R_lin; tends to ``n`` as Omega -> 0 and to ``n_s`` as Omega -> infinity.
    """
    Om = _omega(Omega)
    A = _positive('A', A)
    H = _positive('H', H)
    n = _finite('n (burning-rate exponent)', n)
    n_s = _finite('n_s (pyrolysis pressure exponent)', n_s)
    lam = _lam(Om)
    inv_d = _inv_denominator(lam, A, H)
    return _r_lin(lam, inv_d, A, H, n, n_s)


def _inv_denominator(lam: NDArray[np.complex128], A: NDArray[np.float64],
                     H: NDArray[np.float64]) -> NDArray[np.complex128]:
    # D = lambda + A/lambda - (A + 1) + A H, common to eqs. 19 and 21; returned inverted
    d = np.asarray(np.divide(A, lam))          # 0-d inputs give a scalar, keep an array
    d += lam
    d += A * H - A - 1.0
    return np.divide(1.0, d, out=d)


def _r_lin(lam, inv_d, A, H, n, n_s):  # noqa: PLR0917 (private hot-path helper)
    if np.ndim(n_s) == 0 and float(n_s) == 0.0:
        return (n * A * H) * inv_d
    num = (lam - 1.0) * n_s + n * A * H          # broadcast shape of lambda and the properties
    num *= inv_d
    return num


def nonlinear_response(*, Omega: ArrayLike, A: ArrayLike, H: ArrayLike, E: ArrayLike, n: ArrayLike,
                       n_s: ArrayLike = 0.0, p_ratio: ArrayLike = 0.1
                       ) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """Linear and nonlinear responses R_lin (eq. 19) and R_nl (eqs. 20-21).

    ``R_nl = R_lin + (C1 R_lin^2 + C2 R_lin + C3) p'/p_mean`` with ``C2 = (n - 1)/2`` and
    C1, C3 of eq. 21 (both divided by the denominator of eq. 19).

    Parameters
    ----------
    Omega : array_like
        Dimensionless frequency (>= 0).
    A, H, E : array_like
        Groups of eq. 18 (E > 2: eq. 15 and C3 are singular at E = 2).
    n, n_s : array_like
        Burning-rate and pyrolysis pressure exponents.
    p_ratio : array_like, optional
        Perturbation level p'/p_mean, in [0, 1).

    Returns
    -------
    R_lin, R_nl : ndarray of complex
        Broadcast shape of the inputs.

    Raises
    ------
    SingularActivationEnergyError
        ``E <= 2``.
    ResponseInputError
        Negative Omega, non-positive A or H, p_ratio outside [0, 1).
    """
    Om = _omega(Omega)
    A = _positive('A', A)
    H = _positive('H', H)
    E = _positive('E', E)
    _check_e(E)
    n = _finite('n (burning-rate exponent)', n)
    n_s = _finite('n_s (pyrolysis pressure exponent)', n_s)
    eps = _p_ratio(p_ratio)
    if Om.ndim == 0:
        # in-place arithmetic below needs arrays; numpy turns 0-d results into scalars
        R_lin, R_nl = nonlinear_response(Omega=Om[None], A=A, H=H, E=E, n=n, n_s=n_s, p_ratio=eps)
        if R_lin.shape == (1,):
            return R_lin.reshape(()), R_nl.reshape(())
        return R_lin, R_nl
    lam = _lam(Om)
    inv_d = _inv_denominator(lam, A, H)
    R_lin = _r_lin(lam, inv_d, A, H, n, n_s)
    if np.ndim(eps) == 0 and float(eps) == 0.0:
        return R_lin, R_lin.copy()
    lm1 = lam
    lm1 -= 1.0                                   # lambda is not needed any more
    # bracket = C1 R_lin^2 + C2 R_lin + C3, with C1 = c1 / D and C3 = c3 / D
    c1 = lm1 * ((E - 2.0) / (2.0 * E))
    c1 += 1.0
    c1 *= R_lin
    c1 *= R_lin
    if not (np.ndim(n_s) == 0 and float(n_s) == 0.0):
        k_lin = (2.0 / E) * n_s * n               # coefficient of (lambda - 1) n_s n
        k_quad = (-E / (E - 2.0) * n_s**2 / 2.0 + n_s * (n_s - 1.0) / 2.0
                  + 2.0 * n_s**2 / (E * (E - 2.0)))
        c3 = lm1 * (k_lin + k_quad)
        c3 -= n_s * n
        c1 += c3
    c1 *= inv_d
    c1 += ((n - 1.0) / 2.0) * R_lin
    c1 = c1 * eps if eps.ndim else np.multiply(c1, eps, out=c1)   # eps may add dimensions
    c1 += R_lin
    return R_lin, c1


@dataclass(frozen=True)
class ResponseResult:
    """Result of :func:`response`: the groups of eq. 18 and both responses."""

    A: NDArray[np.float64]
    H: NDArray[np.float64]
    E: NDArray[np.float64]
    Omega: NDArray[np.float64]
    R_lin: NDArray[np.complex128]
    R_nl: NDArray[np.complex128]


def response(*, Omega: ArrayLike, T_s: ArrayLike, T_i: ArrayLike, E_s_R: ArrayLike, Q_s: ArrayLike,
             c: ArrayLike, n: ArrayLike, n_s: ArrayLike = 0.0, p_ratio: ArrayLike = 0.0) -> ResponseResult:
    """R_lin and R_nl (eqs. 19-21) from the physical properties (eq. 18).

    Parameters
    ----------
    Omega : array_like
        Dimensionless frequency ``omega alpha_p / r_b^2`` (>= 0).
    T_s, T_i : array_like
        Surface and grain temperatures, K.
    E_s_R : array_like
        E_s / R, K.
    Q_s : array_like
        Surface heat release, J/kg.
    c : array_like
        Condensed-phase specific heat, J/(kg K).
    n, n_s : array_like
        Burning-rate and pyrolysis pressure exponents.
    p_ratio : array_like, optional
        p'/p_mean (0 gives R_nl = R_lin).
    """
    g = response_parameters(T_s=T_s, T_i=T_i, E_s_R=E_s_R, Q_s=Q_s, c=c)
    Om = _omega(Omega)
    R_lin, R_nl = nonlinear_response(Omega=Om, A=g.A, H=g.H, E=g.E, n=n, n_s=n_s, p_ratio=p_ratio)
    return ResponseResult(A=g.A, H=g.H, E=g.E, Omega=Om, R_lin=R_lin, R_nl=R_nl)


# --------------------------------------------------------------------------- eq. 14-15

def surface_temperature_fluctuation(*, m_ratio: ArrayLike, p_ratio: ArrayLike, E: ArrayLike,
                                    n_s: ArrayLike = 0.0) -> NDArray[np.complex128]:
    """Surface-temperature fluctuation T'_s / T_s of eq. 15 (second-order root of eq. 14).

    Parameters
    ----------
    m_ratio : array_like
        Mass-flux fluctuation m'_s / m_s (may be complex, e.g. ``R * p_ratio``).
    p_ratio : array_like
        Pressure fluctuation p'/p_mean (may be complex).
    E : array_like
        E_s / (R T_s) (> 2).
    n_s : array_like, optional
        Pyrolysis pressure exponent.

    Returns
    -------
    ndarray of complex
        T'_s / T_s, accurate to second order in (m_ratio, p_ratio).
    """
    E = _positive('E', E)
    _check_e(E)
    n_s = _finite('n_s (pyrolysis pressure exponent)', n_s)
    mu = np.asarray(m_ratio, dtype=np.complex128)
    eps = np.asarray(p_ratio, dtype=np.complex128)
    k = 1.0 - 2.0 / E
    first = (k / (E - 2.0)) * (mu - n_s * eps - n_s * (n_s - 1.0) / 2.0 * eps**2)
    second = ((k**2 * mu**2 + k * (4.0 / E) * n_s * mu * eps + (2.0 * n_s / E) ** 2 * eps**2)
              / (2.0 * (E - 2.0)))
    return n_s**2 * eps**2 / (2.0 * (E - 2.0)) + first - second


def surface_temperature_fluctuation_exact(*, m_ratio: ArrayLike, p_ratio: ArrayLike, E: ArrayLike,
                                          n_s: ArrayLike = 0.0) -> NDArray[np.complex128]:
    """Exact root of the quadratic eq. 14 in T'_s/T_s that eq. 15 expands (for inspection).

    The root continuous with T'_s = 0 at zero perturbation:
    ``theta = 2 c0 / (-b - sqrt(b^2 - 4 a c0))`` with ``a = E(E-2)/2``,
    ``b = E (1 + n_s p_ratio)``, ``c0 = n_s p_ratio + n_s (n_s-1)/2 p_ratio^2 - m_ratio``
    (written so that it does not cancel for small perturbations).
    """
    E = _positive('E', E)
    _check_e(E)
    n_s = _finite('n_s (pyrolysis pressure exponent)', n_s)
    mu = np.asarray(m_ratio, dtype=np.complex128)
    eps = np.asarray(p_ratio, dtype=np.complex128)
    a = E * (E - 2.0) / 2.0
    b = E * (1.0 + n_s * eps)
    c0 = n_s * eps + n_s * (n_s - 1.0) / 2.0 * eps**2 - mu
    return 2.0 * c0 / (-b - np.sqrt(b * b - 4.0 * a * c0))


# --------------------------------------------------------------------------- Denison-Baum form

def denison_baum_response(*, Omega: ArrayLike, A: ArrayLike, B: ArrayLike, n: ArrayLike
                          ) -> NDArray[np.complex128]:
    """Denison-Baum / Culick form ``n A B / (lambda + A/lambda - (1 + A) + A B)``.

    Written independently of eq. 19 (to which it reduces for n_s = 0, H = B) so that the
    two can be checked against each other.
    """
    lam = eigenvalue(Omega)
    A = _positive('A', A)
    B = _positive('B', B)
    return n * A * B / (lam + A / lam - (1.0 + A) + A * B)


def intrinsic_stability_limit(H: ArrayLike) -> NDArray[np.float64]:
    """A on the intrinsic-stability boundary of eq. 19, ``A = (1 + H)/(1 - H)^2``.

    The denominator of eq. 19 (which does not depend on n_s) vanishes at a real frequency
    only on this curve, at ``Omega* = A sqrt(H)`` with ``lambda* = (1 + i sqrt(H))/(1 - H)``.
    For A above it the steady burning is intrinsically unstable; for ``H >= 1`` there is no
    real-frequency zero (returned as ``inf``).
    """
    H = _positive('H', H)
    with np.errstate(divide='ignore'):
        return np.where(H < 1.0, (1.0 + H) / np.square(1.0 - np.minimum(H, 1.0)), np.inf)


def intrinsic_modes(*, A: float, H: float) -> NDArray[np.complex128]:
    """Complex dimensionless frequencies of the free (unforced) modes of eq. 19's denominator.

    ``D(lambda) = 0`` is ``lambda^2 - (1 + A - A H) lambda + A = 0``; each root with
    ``Re(lambda) > 1/2`` (the admissible branch of eq. 6) gives
    ``Omega = -i lambda (lambda - 1)``. With exp(i omega t) a mode grows when
    ``Im(Omega) < 0``. Returns the admissible Omegas (0, 1 or 2 values).
    """
    _positive('A', A)
    _positive('H', H)
    roots = np.roots([1.0, -(1.0 + A - A * H), A]).astype(np.complex128)
    roots = roots[roots.real > 0.5]
    return -1j * roots * (roots - 1.0)
