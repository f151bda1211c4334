"""Exceptions of srm_stand.

Every message is one line naming the file, topic, channel or parameter at fault.
"""

from __future__ import annotations

__all__ = [
    'BagError',
    'BridgeError',
    'DamagedBagError',
    'DaqError',
    'DaqImportError',
    'DaqProtocolError',
    'DataFileError',
    'NetworkError',
    'RecorderError',
    'ReplayError',
    'SecurityError',
    'SrmStandError',
    'SyntheticError',
]


class SrmStandError(Exception):
    """Base class of every srm_stand error."""


class BridgeError(SrmStandError, ValueError):
    """The Foxglove bridge cannot start (bad parameter, port in use) or cannot serve a topic."""


class DataFileError(SrmStandError, ValueError):
    """A motor, propellant, scenario or params data file is missing or malformed."""


class BagError(SrmStandError):
    """A bag cannot be opened, or holds no usable data on the requested topic."""


class DaqError(SrmStandError, ValueError):
    """Live acquisition: a source, sender, trigger or acquisition parameter is unusable."""


class DaqProtocolError(DaqError):
    """Bytes received from a DAQ stream break the srm-daq framing (docs/daq-protocol.md)."""


class DamagedBagError(BagError):
    """A bag's bytes are damaged (CRC mismatch, cut, unreadable record, undecodable message).

    The message names the file, the damaged record-time span and byte offsets, and the fix
    (``srm verify``, ``srm record --recover``, ``--skip-damaged``). ``path`` is the bag and
    ``spans`` the :class:`srm_stand.integrity.DamagedSpan` objects found so far.
    """

    def __init__(self, message: str, *, path: object = None, spans: tuple = ()) -> None:
        super().__init__(message)
        self.path = path
        self.spans = tuple(spans)


class DaqImportError(SrmStandError, ValueError):
    """Lab data could not be converted into a canonical bag (no output is left behind)."""


class RecorderError(SrmStandError):
    """A recording cannot be created, written, or recovered."""


class NetworkError(SrmStandError, ValueError):
    """A network mode, discovery server or interface setting is unusable (docs/network.md)."""


class SecurityError(SrmStandError, ValueError):
    """A DDS Security keystore, enclave, certificate or permissions file is unusable."""


class ReplayError(SrmStandError, ValueError):
    """A replay or launcher parameter is invalid, or a replay control request cannot be served."""


class SyntheticError(SrmStandError, ValueError):
    """A synthetic-firing model or scenario parameter is missing or out of its accepted range."""
