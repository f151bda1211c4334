"""How the launcher starts a node: ``python -m srm_stand.node_boot MODULE --ros-args ...``.

Before the node module is imported (rclpy and the message packages take a while), this:

* asks the kernel to send SIGTERM to the node when the launcher dies, even by SIGKILL
  (:func:`srm_stand.base_node.die_with_parent` semantics, ``prctl(PR_SET_PDEATHSIG)`` through
  ctypes; no rclpy needed), so that no node outlives its launcher;
* turns SIGINT, SIGTERM and SIGHUP into a quiet exit while the module is still importing
  (no KeyboardInterrupt traceback); once the node runs, :func:`srm_stand.base_node.run_node`
  installs its own handlers (stop flag, clean shutdown);
* reports a module that does not import as one line and exit code :data:`IMPORT_FAILED`.

This module never imports rclpy.
"""

from __future__ import annotations

import ctypes
import importlib
import os
import signal
import sys

__all__ = ['IMPORT_FAILED', 'main', 'set_parent_death_signal']

#: exit code of a node whose module does not import
IMPORT_FAILED = 3
_PR_SET_PDEATHSIG = 1


def set_parent_death_signal(sig: int = signal.SIGTERM) -> bool:
    """``prctl(PR_SET_PDEATHSIG, sig)``: ``sig`` reaches us when our parent dies (Linux).

    If the parent (``$SRM_LAUNCHER_PID``) is already gone, ``sig`` is sent at once.
    Returns False where ``prctl`` is not available.
    """
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) != 0:
            return False
    except (OSError, AttributeError):
        return False
    expected = os.environ.get('SRM_LAUNCHER_PID')
    if expected and expected.isdigit() and os.getppid() != int(expected):
        os.kill(os.getpid(), sig)
    return True


def _quiet_exit(_signum: int, _frame: object) -> None:
    raise SystemExit(0)


def main(argv: list[str] | None = None) -> int:
    """Import ``argv[0]`` (a node module) and run its ``main()`` with the rest of ``argv``."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args:
        print('usage: python -m srm_stand.node_boot MODULE [ARGS ...]', file=sys.stderr)
        return 2
    set_parent_death_signal()
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _quiet_exit)
    module_name, rest = args[0], args[1:]
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        print(f'module {module_name} does not import ({type(exc).__name__}: {exc})'.splitlines()[0],
              file=sys.stderr, flush=True)
        return IMPORT_FAILED
    sys.argv = [module_name, *rest]
    rc = int(module.main(rest) or 0)
    # The node has shut down (rclpy, bag closed): skip the interpreter's slow teardown of
    # numpy/scipy/rclpy modules, which only delays the stop of the graph.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(rc)


if __name__ == '__main__':
    sys.exit(main())
