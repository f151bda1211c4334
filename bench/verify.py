"""``srm verify`` throughput on a 1 GB recording, and ``srm record --recover`` time.

The recording is written by the recorder's writer (:class:`srm_stand.recorder.BagRecorder`,
the defaults of ``srm record``: 1 MiB / 0.25 s chunks with CRCs, uncompressed) into a
temporary directory: 20 kHz pressure and thrust SampleBlocks of 10 ms (200 samples) plus
the 1 kHz decimated pressure, as the demo graph records them. It is deleted afterwards.

Measured, each as the median of ``--repeat`` runs (the file is in the page cache after it
is written, as it is right after a recording; a cold read from disk is bounded by the disk):

* ``srm verify BAG`` (every chunk CRC, record, CDR decode and SampleBlock invariant; the
  file is walked in two parts on the two cores), and the same with ``-j 1``, MB/s;
* ``srm verify --no-decode`` (CRCs and record structure only), MB/s;
* ``srm record --recover`` of the same recording cut at 90 % (a ``kill -9``), s;
* ``srm verify`` of two recordings at once (``-j 2``, both cores), MB/s.

Usage: ``source tools/env.sh && python bench/verify.py [--size-mb 1000] [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_line, update_section

from srm_stand import bag_io
from srm_stand.recorder import BagRecorder

SB = 'srm_interfaces/msg/SampleBlock'


def _templates(ts: object, sensor: str, quantity: str, unit: str, *, level: float,
               n: int = 64) -> tuple[list[bytearray], int, int]:
    """Pre-serialized SampleBlocks (varied samples) and the byte offsets of stamp and first_index."""
    rng = np.random.default_rng(1)
    out = []
    for _ in range(n):
        samples = level * (1 + 0.05 * rng.standard_normal(200))
        b = bag_io.Block(stamp_ns=0, sensor_id=sensor, frame_id='head_end', quantity=quantity, unit=unit,
                         sample_rate=20_000.0, first_index=0, samples=samples)
        out.append(bytearray(ts.serialize_cdr(bag_io.block_to_msg(b), SB)))
    probe = bag_io.Block(stamp_ns=0, sensor_id=sensor, frame_id='head_end', quantity=quantity, unit=unit,
                         sample_rate=20_000.0, first_index=0x0102030405060708, samples=np.zeros(200))
    raw = bytes(ts.serialize_cdr(bag_io.block_to_msg(probe), SB))
    first_off = raw.index(struct.pack('<Q', 0x0102030405060708))
    return out, 4, first_off


def write_recording(path: Path, size_mb: float) -> tuple[int, float]:
    """A recording of about ``size_mb`` MB; returns (messages, seconds of record time)."""
    ts = bag_io.typestore()
    templates = {'p': _templates(ts, 'p_head', 'pressure', 'Pa', level=7e6),
                 'f': _templates(ts, 'thrust', 'force', 'N', level=2e4)}
    fp = ts.types['sensor_msgs/msg/FluidPressure']
    hdr = ts.types['std_msgs/msg/Header']
    stamp_t = ts.types['builtin_interfaces/msg/Time']
    target = size_mb * 1e6
    n = 0
    t0 = 1_700_000_000_000_000_000
    with BagRecorder(path) as rec:
        p_id = rec.add_topic(bag_io.PRESSURE_BLOCK_TOPIC, SB)
        f_id = rec.add_topic(bag_io.THRUST_BLOCK_TOPIC, SB)
        d_id = rec.add_topic('/stand/pressure', 'sensor_msgs/msg/FluidPressure')
        k = 0
        while rec._sink.tell() < target:       # bytes written so far
            stamp = t0 + k * 10_000_000
            sec, nsec = divmod(stamp, 1_000_000_000)
            for tid, key in ((p_id, 'p'), (f_id, 'f')):
                pool, stamp_off, first_off = templates[key]
                msg = pool[k % len(pool)]
                struct.pack_into('<iI', msg, stamp_off, sec, nsec)
                struct.pack_into('<Q', msg, first_off, 200 * k)
                rec.write(tid, stamp + 10_000_000, bytes(msg))
                n += 1
            for j in range(10):
                s2 = stamp + j * 1_000_000
                m = fp(header=hdr(stamp=stamp_t(sec=s2 // 10**9, nanosec=s2 % 10**9), frame_id='head_end'),
                       fluid_pressure=7e6, variance=0.0)
                rec.write(d_id, s2 + 1_000_000, ts.serialize_cdr(m, 'sensor_msgs/msg/FluidPressure'))
                n += 1
            k += 1
    return n, k * 0.01


CPU: dict[str, list[float]] = {}


def _srm(*args: str) -> float:
    """Wall time of one ``srm`` command; its CPU time (user + sys, all its processes) goes to CPU."""
    import resource

    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    res = subprocess.run([sys.executable, '-m', 'srm_stand.cli', *args], capture_output=True, text=True,
                         check=False)
    dt = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    key = ' '.join(a for a in args if not a.startswith('/'))
    CPU.setdefault(key, []).append(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime)
    if res.returncode not in (0, 1):
        raise SystemExit(f'srm {" ".join(args)} failed: {res.stderr.strip()}')
    return dt


def _cpu(*args: str) -> float:
    return statistics.median(CPU[' '.join(a for a in args if not a.startswith('/'))])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--size-mb', type=float, default=1000.0)
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--no-doc', action='store_true', help='print only, do not update docs/benchmarks.md')
    parser.add_argument('--note', default='', help='extra line for the doc (e.g. machine shared/loaded)')
    args = parser.parse_args()
    import os

    load_start = os.getloadavg()[0]
    tmp = Path(tempfile.mkdtemp(prefix='srm_bench_verify_'))
    try:
        bag = tmp / 'rec'
        t = time.perf_counter()
        n, seconds = write_recording(bag, args.size_mb)
        t_write = time.perf_counter() - t
        size = sum(f.stat().st_size for f in bag.glob('*.mcap'))
        mb = size / 1e6
        full = statistics.median(_srm('verify', str(bag)) for _ in range(args.repeat))
        single = statistics.median(_srm('verify', '-j', '1', str(bag)) for _ in range(args.repeat))
        nodec = statistics.median(_srm('verify', '--no-decode', str(bag)) for _ in range(args.repeat))
        startup = statistics.median(_srm('verify', '--help') for _ in range(args.repeat))
        bag2 = tmp / 'rec2'
        shutil.copytree(bag, bag2)
        both = statistics.median(_srm('verify', '-j', '2', str(bag), str(bag2)) for _ in range(args.repeat))
        shutil.rmtree(bag2)
        recovers = []
        for _ in range(args.repeat):
            cut = tmp / 'cut'
            shutil.rmtree(cut, ignore_errors=True)
            shutil.copytree(bag, cut)
            (f,) = cut.glob('*.mcap')
            with f.open('r+b') as fh:
                fh.truncate(int(size * 0.9))
            recovers.append(_srm('record', '--recover', '--no-backup', str(cut)))
            shutil.rmtree(cut)
        rec_t = statistics.median(recovers)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    lines = [
        f'{machine_line()} {os.cpu_count()} cores; load average {load_start:.1f} at the start, '
        f'{os.getloadavg()[0]:.1f} at the end' + (
            ' (the machine was shared with other work: wall-clock figures are lower bounds; the `-j` default '
            'splits one big file only over the idle cores)' if max(load_start, os.getloadavg()[0]) > 0.5
            else ' (idle)') + '.',
        *([args.note] if args.note else []),
        '',
        f'Recording: {mb:.0f} MB, {n} messages ({seconds:.0f} s of 20 kHz pressure + thrust blocks and the '
        f'1 kHz decimated pressure), written by `BagRecorder` in {t_write:.1f} s; page cache warm. '
        f'Median of {args.repeat} runs of the command (process start-up {startup:.2f} s included).',
        '',
        '| command | wall time, s | MB/s (wall) | CPU time, s | MB per CPU-second | target |',
        '|---|---|---|---|---|---|',
        f'| `srm verify BAG` (CRCs, records, CDR decode, SampleBlock invariants; idle cores) | {full:.2f} | '
        f'{mb / full:.0f} | {_cpu("verify"):.2f} | {mb / _cpu("verify"):.0f} | >= 200 MB/s |',
        f'| `srm verify -j 1 BAG` (the same in one process) | {single:.2f} | {mb / single:.0f} | '
        f'{_cpu("verify", "-j", "1"):.2f} | {mb / _cpu("verify", "-j", "1"):.0f} | |',
        f'| `srm verify --no-decode BAG` (CRCs and records only) | {nodec:.2f} | {mb / nodec:.0f} | '
        f'{_cpu("verify", "--no-decode"):.2f} | {mb / _cpu("verify", "--no-decode"):.0f} | |',
        f'| `srm verify -j 2 BAG BAG2` (two bags, both cores) | {both:.2f} | {2 * mb / both:.0f} | '
        f'{_cpu("verify", "-j", "2"):.2f} | {2 * mb / _cpu("verify", "-j", "2"):.0f} | |',
        f'| `srm record --recover --no-backup` (cut at 90 %) | {rec_t:.2f} | {0.9 * mb / rec_t:.0f} | '
        f'{_cpu("record", "--recover", "--no-backup"):.2f} | '
        f'{0.9 * mb / _cpu("record", "--recover", "--no-backup"):.0f} | |',
        '',
        'CPU time is user + system time of the command and of every process it started (the workers that '
        'walk the parts of one big file are waited for, so `RUSAGE_CHILDREN` includes them). MB per '
        'CPU-second is what one core achieves when it is not shared: with `-j 1` it is the idle-machine '
        'wall-clock throughput of one process (start-up included).',
        '',
        'Command: `source tools/env.sh && python bench/verify.py` (`--size-mb`, `--repeat`).',
    ]
    text = '## srm verify / srm record --recover (bench/verify.py)\n\n' + '\n'.join(lines)
    print(text)
    if not args.no_doc:
        update_section('verify', text)


if __name__ == '__main__':
    main()
