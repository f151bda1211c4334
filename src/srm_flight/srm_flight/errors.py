"""Exceptions of srm_flight.

Every message is one line naming the input or parameter at fault.
"""

from __future__ import annotations

__all__ = [
    'AeroTableError',
    'AeroTableWarning',
    'AtmosphereError',
    'DispersionError',
    'FlightError',
    'FlightInputError',
    'MassDataWarning',
    'RocketDataError',
    'StabilityWarning',
    'ThrustDataError',
    'ThrustDataWarning',
]


class FlightError(ValueError):
    """Base class of every srm_flight error."""


class AtmosphereError(FlightError):
    """An altitude outside the standard atmosphere's range."""


class AeroTableError(FlightError):
    """An aerodynamic table is malformed (holes, shape, grid not increasing)."""


class RocketDataError(FlightError):
    """A rocket data file is missing keys or holds inconsistent mass or geometry data."""


class ThrustDataError(FlightError):
    """A thrust source cannot be used (NaN, negative samples, time going backwards, ...)."""


class FlightInputError(FlightError):
    """A flight input out of range (elevation outside (0, 90) deg, ...)."""


class DispersionError(FlightError):
    """A dispersion input is invalid (negative sigma, unknown input, n out of range, ...)."""


class AeroTableWarning(UserWarning):
    """An aerodynamic table was evaluated outside its grid (values clamped)."""


class ThrustDataWarning(UserWarning):
    """A thrust source was repaired (gaps bridged, small negative samples clipped)."""


class StabilityWarning(UserWarning):
    """The rocket is statically unstable (centre of pressure ahead of the CG somewhere)."""


class MassDataWarning(UserWarning):
    """Propellant burned (from thrust and I_sp or c*) inconsistent with the rocket's propellant mass."""
