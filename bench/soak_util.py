"""Helpers of bench/startup.py and bench/soak.py: run the graph, read what it recorded, load the CPU."""

from __future__ import annotations

import contextlib
import json
import os
import random
import signal
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VIOLENT = ROOT / 'bags' / 'sprm01_233K_violent'
#: topics whose counts depend on wall time (100 Hz /clock, 2 Hz status, 1 Hz diagnostics, 5 Hz path)
WALL_TIMED = ('/clock', '/stand/replay/status', '/diagnostics', '/flight/path', '/rosout',
              '/parameter_events')


@dataclass
class GraphRun:
    """One ``srm run``/``srm demo`` and what its recording holds."""

    rc: int
    output: str
    wall_s: float
    run_dir: Path | None
    t_command_ns: int
    counts: dict[str, int] = field(default_factory=dict)
    first_block_ns: int | None = None
    last_flight_ns: int | None = None
    closed_ns: int | None = None
    summary: dict[str, float] = field(default_factory=dict)
    stats: dict = field(default_factory=dict)

    @property
    def first_block_s(self) -> float:
        """Command start to the first recorded pressure block, s."""
        return (self.first_block_ns - self.t_command_ns) * 1e-9 if self.first_block_ns else float('nan')

    @property
    def close_after_flight_s(self) -> float:
        """Last /flight/* message to the closed MCAP (metadata.yaml written), s."""
        if self.closed_ns is None or self.last_flight_ns is None:
            return float('nan')
        return (self.closed_ns - self.last_flight_ns) * 1e-9


def domain_env() -> dict[str, str]:
    """The environment with a ROS domain of our own (other graphs on the machine stay out)."""
    env = dict(os.environ)
    # 120..200: outside the 1..100 the test runs reserve (test/conftest.py), so no other graph hears us
    env['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(120, 200))
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    return env


def read_run(run: GraphRun) -> None:
    """Fill counts, first-block / last-flight log times, close time and flight summary from the bag."""
    from srm_stand.bag_io import open_reader, typestore

    d = run.run_dir
    if d is None or not (d / 'metadata.yaml').exists():
        return
    run.closed_ns = max(p.stat().st_mtime_ns for p in d.iterdir() if p.suffix in ('.mcap', '.yaml'))
    ts = typestore()
    reader = open_reader(d)
    try:
        run.counts = {c.topic: c.msgcount for c in reader.connections}
        wanted = [c for c in reader.connections
                  if c.topic == '/stand/pressure/block' or c.topic.startswith('/flight/')]
        for conn, t, raw in reader.messages(connections=wanted):
            if conn.topic == '/stand/pressure/block':
                run.first_block_ns = t if run.first_block_ns is None else min(run.first_block_ns, t)
            else:
                run.last_flight_ns = t if run.last_flight_ns is None else max(run.last_flight_ns, t)
                if conn.topic == '/flight/summary':
                    m = ts.deserialize_cdr(raw, conn.msgtype)
                    run.summary = {'range': m.range, 'apogee': m.apogee, 'flight_time': m.flight_time,
                                   'status': getattr(m, 'status', 0)}
    finally:
        reader.close()
    stats = d / 'run_stats.json'
    if stats.exists():
        run.stats = json.loads(stats.read_text())


def run_graph(args: Sequence[str], *, run_dir: Path | None, env: dict[str, str], timeout: float = 180.0,
              cwd: Path = ROOT) -> GraphRun:
    """Run ``args`` (a command line), wait for it, read the recording in ``run_dir``."""
    t_ns = time.time_ns()
    t0 = time.monotonic()
    proc = subprocess.run(list(args), capture_output=True, text=True, env=env, cwd=cwd, timeout=timeout,
                          check=False)
    out = proc.stdout + proc.stderr
    if run_dir is None:  # srm demo prints its run directory
        lines = [ln for ln in proc.stdout.splitlines() if ln.startswith('/') and '/runs/' in ln]
        run_dir = Path(lines[-1]) if lines else None
    run = GraphRun(proc.returncode, out, time.monotonic() - t0, run_dir, t_ns)
    read_run(run)
    return run


def offline_range(bag: Path, env: dict[str, str]) -> float:
    """Range of ``srm fly`` on the bag's thrust at 45 deg, m."""
    proc = subprocess.run([sys.executable, '-m', 'srm_stand.cli', 'fly', '--thrust', str(bag), '--elevation',
                           '45', '--json'], capture_output=True, text=True, env=env, check=True)
    return float(json.loads(proc.stdout)['summary']['range_m'])


@contextlib.contextmanager
def busy_loops(n: int) -> Iterator[list[int]]:
    """``n`` processes spinning a CPU each (stopped by pid at exit)."""
    procs = [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(n)]
    try:
        yield [p.pid for p in procs]
    finally:
        for p in procs:
            p.send_signal(signal.SIGKILL)
            p.wait()


def median(values: Sequence[float]) -> float:
    v = sorted(values)
    return v[len(v) // 2] if len(v) % 2 else 0.5 * (v[len(v) // 2 - 1] + v[len(v) // 2])
