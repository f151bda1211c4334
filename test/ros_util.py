"""Start and stop real node processes for ROS integration tests."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterable, Sequence
from pathlib import Path

__all__ = ['NodeProcess', 'SrmProcess', 'pid_alive', 'start_node', 'wait_pids_gone']

REPO = Path(__file__).resolve().parents[1]


def pid_alive(pid: int) -> bool:
    """True while process ``pid`` exists and is not a zombie."""
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != 'Z'


def wait_pids_gone(pids: Iterable[int], timeout: float) -> list[int]:
    """Wait until none of ``pids`` is alive (at most ``timeout`` s); returns those still alive."""
    pids = list(pids)
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end and any(pid_alive(p) for p in pids):
        time.sleep(0.05)
    return [p for p in pids if pid_alive(p)]


class NodeProcess:
    """A node running in a child process (``python -m MODULE --ros-args ...``)."""

    def __init__(self, module: str, ros_args: Sequence[str], *, log_dir: Path) -> None:
        self.module = module
        log_dir.mkdir(parents=True, exist_ok=True)
        self.log_path = log_dir / f'{module.rsplit(".", 1)[-1]}-{time.monotonic_ns()}.log'
        self._log = self.log_path.open('wb')
        self.proc = subprocess.Popen(
            [sys.executable, '-m', module, '--ros-args', *ros_args],
            stdout=self._log, stderr=subprocess.STDOUT, env=os.environ.copy())

    def log(self) -> str:
        """What the node printed so far."""
        self._log.flush()
        return self.log_path.read_text(errors='replace')

    def wait(self, timeout: float) -> int:
        """Wait for the node to exit by itself; returns its exit code."""
        return self.proc.wait(timeout=timeout)

    def stop(self, timeout: float = 10.0) -> int:
        """SIGINT (Ctrl-C), as a user would; SIGKILL only if it hangs. Returns the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()
        return self.proc.returncode


def start_node(module: str, *ros_args: str, log_dir: Path) -> NodeProcess:
    """Start ``python -m module --ros-args *ros_args`` with the test's ROS environment."""
    return NodeProcess(module, ros_args, log_dir=log_dir)


class SrmProcess:
    """``srm ARGS`` (``python -m srm_stand.cli``) in a child process, its output (stdout and
    stderr) collected line by line in :attr:`lines` by a reader thread."""

    def __init__(self, *args: str, env: dict[str, str] | None = None, cwd: Path = REPO) -> None:
        self.proc = subprocess.Popen([sys.executable, '-m', 'srm_stand.cli', *args], stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True, cwd=cwd,
                                     env=os.environ.copy() if env is None else env)
        self.lines: list[str] = []
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip('\n'))

    @property
    def text(self) -> str:
        """Everything printed so far."""
        return '\n'.join(self.lines)

    def wait_line(self, text: str, timeout: float) -> None:
        """Wait for a line containing ``text``; AssertionError with the output if none comes."""
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            if any(text in ln for ln in self.lines):
                return
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f'no line with {text!r}:\n' + self.text)

    def wait(self, timeout: float) -> int:
        """Wait for the command to exit by itself; returns its exit code."""
        rc = self.proc.wait(timeout=timeout)
        self._t.join(timeout=5)
        return rc

    def stop(self, timeout: float = 60.0) -> int:
        """SIGINT (Ctrl-C), as a user would; SIGKILL only if it hangs. Returns the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            rc = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait()
        self._t.join(timeout=5)
        return rc

    def kill(self) -> None:
        """SIGKILL, if still running; then wait (at most 20 s) until the nodes it started are gone.

        The nodes die with the launcher (PR_SET_PDEATHSIG) but take a moment to shut down; a
        test that failed must not leave them in the ROS domain of the next test.
        """
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
            wait_pids_gone(self.pids().values(), 20.0)

    def pids(self) -> dict[str, int]:
        """Module -> pid of every node the launcher said it started."""
        out = {}
        for line in list(self.lines):
            m = re.search(r'started (\S+) \(pid (\d+)\)', line)
            if m:
                out[m.group(1)] = int(m.group(2))
        return out
