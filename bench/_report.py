"""Write one benchmark's figures into its own section of docs/benchmarks.md.

Each benchmark script owns the text between ``<!-- bench:NAME -->`` and
``<!-- /bench:NAME -->``; other sections are left as they are.
"""

from __future__ import annotations

import fcntl
import platform
import re
import subprocess
from datetime import UTC, datetime
from pathlib import Path

__all__ = ['cpu_speed_ms', 'machine_line', 'update_section']

DOC = Path(__file__).resolve().parents[1] / 'docs' / 'benchmarks.md'
HEADER = (
    '# Benchmarks\n\n'
    'Figures written by the scripts in `bench/` from real runs (never edited by hand).\n'
    'Re-run one with `source tools/env.sh && python bench/<script>.py` (the command is in each section).\n'
)


def machine_line() -> str:
    """One line describing the machine and the time of the run."""
    try:
        cpu = subprocess.run(['sh', '-c', "grep -m1 'model name' /proc/cpuinfo | cut -d: -f2"],
                             capture_output=True, text=True, check=False).stdout.strip()
    except OSError:
        cpu = platform.processor()
    now = datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC')
    return f'Measured {now} on {cpu or "unknown CPU"}, Python {platform.python_version()}.'


def cpu_speed_ms(repeats: int = 5) -> float:
    """Median CPU time, ms, of a fixed piece of work (a Python loop and 200 FFTs of 32768 points):
    a rough indicator of this machine's speed at this moment (a virtual machine's speed varies
    with its host's other tenants; this small, cache-resident work does not catch every slowdown)."""
    import time

    import numpy as np

    x = np.random.default_rng(0).normal(size=1 << 15)
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        s = 0
        for i in range(300_000):
            s += i
        for _ in range(200):
            np.fft.rfft(x)
        times.append(time.process_time() - t0)
    return 1e3 * float(np.median(times))


def update_section(name: str, body: str) -> None:
    """Replace (or append) the section ``name`` of docs/benchmarks.md with ``body``."""
    DOC.parent.mkdir(parents=True, exist_ok=True)
    with open(DOC.with_suffix('.lock'), 'w') as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        text = DOC.read_text() if DOC.exists() else HEADER
        block = f'<!-- bench:{name} -->\n{body.rstrip()}\n<!-- /bench:{name} -->'
        pattern = re.compile(rf'<!-- bench:{re.escape(name)} -->.*?<!-- /bench:{re.escape(name)} -->',
                             re.DOTALL)
        text = pattern.sub(lambda _: block, text) if pattern.search(text) else f'{text.rstrip()}\n\n{block}\n'
        DOC.write_text(text)
