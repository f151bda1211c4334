"""Stop signals of ``srm run`` / ``srm demo`` caught from their first moment.

The ``srm`` dispatcher calls :func:`catch_early` before it imports the launcher, so a SIGINT,
SIGTERM or SIGHUP that arrives while the launcher still imports (also one that would be
ignored: a command started in the background by a script inherits SIG_IGN for SIGINT) is kept
in :data:`received`; the launcher's own handlers take over and honour it.
"""

from __future__ import annotations

import signal

__all__ = ['STOP_SIGNALS', 'catch_early', 'received']

#: SIGHUP: the terminal or SSH session went away
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
#: signals caught before the launcher installed its handlers, in arrival order
received: list[int] = []


def _keep(signum: int, _frame: object) -> None:
    received.append(signum)


def catch_early() -> None:
    """Keep every stop signal in :data:`received` until someone installs other handlers."""
    for sig in STOP_SIGNALS:
        signal.signal(sig, _keep)
