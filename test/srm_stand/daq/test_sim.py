"""srm daq-sim: a scenario and a bag streamed through the sender API; one-line errors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
from _daq_sink import ListSink, wait_for

from srm_stand.bag_io import iter_blocks
from srm_stand.daq.acquisition import Acquisition
from srm_stand.synthetic import generate

ROOT = Path(__file__).resolve().parents[3]


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, '-m', 'srm_stand.cli', 'daq-sim', *args],
        capture_output=True,
        check=False,
        text=True,
        timeout=120,
        cwd=ROOT,
    )


def test_scenario_streamed_with_drops_and_timestamps() -> None:
    sink = ListSink()
    acq = Acquisition('tcp://127.0.0.1:0', sink)
    acq.start()
    try:
        r = _run(
            'sprm01_313K_hf', '--to', acq.url, '--rate', '0', '--dtype', 'float32', '--drop-frames', '3,4'
        )
        assert r.returncode == 0, r.stderr
        wait_for(lambda: acq.assembler.session_id is None and acq.wait_idle(0.1), what='BYE')
    finally:
        acq.stop()
    fir = generate('sprm01_313K_hf')
    p = fir.channels[0]
    got = [b for b in sink.blocks if b.sensor_id == p.sensor_id]
    n = round(0.01 * p.sample_rate)
    assert [(g.index, g.missing) for g in sink.gaps if g.sensor_id == p.sensor_id] == [(3 * n, 2 * n)]
    assert sum(len(b.samples) for b in got) == len(p.samples) - 2 * n
    b5 = next(b for b in got if b.first_index == 5 * n)
    np.testing.assert_array_equal(b5.samples, p.samples[5 * n : 6 * n].astype(np.float32))
    assert b5.stamp_ns == p.t0_ns + round(5 * n / p.sample_rate * 1e9)
    assert sink.records[0].firing.scenario == 'sprm01_313K_hf' and 'daq-sim' in r.stderr


def test_bag_at_live_pace_over_udp_with_receiver_stamps() -> None:
    sink = ListSink()
    acq = Acquisition('udp://127.0.0.1:0', sink)
    acq.start()
    try:
        r = _run('sprm01_313K_hf', '--to', acq.url, '--rate', '4', '--no-timestamps')
        assert r.returncode == 0, r.stderr
        wait_for(lambda: acq.assembler.session_id is None and acq.wait_idle(0.1), what='BYE')
    finally:
        acq.stop()
    ref = list(iter_blocks(ROOT / 'bags' / 'sprm01_313K_hf'))
    got = [b for b in sink.blocks if b.quantity == 'pressure']
    assert [b.first_index for b in got] == [b.first_index for b in ref]
    for a, b in zip(ref, got, strict=True):
        np.testing.assert_array_equal(a.samples, b.samples)
    wall = (got[-1].stamp_ns - got[0].stamp_ns) / 1e9
    assert abs(wall - (ref[-1].stamp_ns - ref[0].stamp_ns) / 1e9) < 1e-6  # stamps follow the sample index


def test_bad_arguments_are_one_line() -> None:
    r = _run('no_such_thing', '--to', 'tcp://127.0.0.1:9')
    assert r.returncode == 1 and r.stderr.count('\n') == 1
    assert 'srm daq-sim: no_such_thing: neither a bag' in r.stderr
    r = _run('sprm01_313K_hf', '--to', 'ftp://x')
    assert r.returncode == 1 and "--to: 'ftp://x' is not tcp://HOST:PORT" in r.stderr
    r = _run('sprm01_313K_hf', '--to', 'tcp://127.0.0.1:1', '--connect-timeout', '0.2')
    assert r.returncode == 1 and 'tcp://127.0.0.1:1: cannot connect' in r.stderr
    r = _run('sprm01_313K_hf', '--to', 'tcp://127.0.0.1:1', '--drop-frames', 'x')
    assert r.returncode == 2 and "--drop-frames: 'x' is not a list of integers" in r.stderr


def test_reconnect_injection_gives_an_exact_reconnect_gap() -> None:
    sink = ListSink()
    acq = Acquisition('tcp://127.0.0.1:0', sink)
    acq.start()
    try:
        r = _run(
            'sprm01_313K_hf',
            '--to',
            acq.url,
            '--rate',
            '0',
            '--reconnect-at',
            '20',
            '--lose-on-reconnect',
            '2',
        )
        assert r.returncode == 0, r.stderr
        wait_for(lambda: acq.assembler.session_id is None and acq.wait_idle(0.1), what='BYE')
    finally:
        acq.stop()
    gaps = [(g.sensor_id, g.index, g.missing, g.reason, g.frames) for g in sink.gaps]
    assert gaps == [('p_head', 4000, 400, 'reconnect', 2), ('thrust', 4000, 400, 'reconnect', 2)]
    assert acq.stats()['sessions'] == 1 and acq.stats()['records'] == 1


def test_the_blocks_of_every_channel_of_a_frame_come_before_its_end_batch() -> None:
    # the acquisition node publishes the decimated streams at end_batch: after the blocks of
    # every channel completed by one DAQ frame, so that they do not delay the other channels
    from srm_stand.daq.sender import ChannelSpec, DaqSender

    sink = ListSink()
    acq = Acquisition('tcp://127.0.0.1:0', sink, block_duration=0.01)
    acq.start()
    try:
        chans = [ChannelSpec(f'p_{k}', 'pressure', 'Pa', 10_000.0, dtype='float32') for k in range(3)]
        tx = DaqSender(acq.url, chans)
        for _ in range(5):  # 10 ms frames: each completes one 10 ms block per channel
            tx.send(np.full((100, 3), 5e6, dtype=np.float32))
        tx.close()
        wait_for(lambda: len(sink.blocks) == 15 and acq.wait_idle(0.1), what='15 blocks')
    finally:
        acq.stop()
    calls = sink.calls[sink.calls.index(('block', 'p_0')):]
    # an end_batch after HELLO or BYE (no block) is left out
    frames = [c for i, c in enumerate(calls) if c[0] == 'block' or calls[i - 1][0] == 'block']
    per_frame = [('block', 'p_0'), ('block', 'p_1'), ('block', 'p_2'), ('end_batch',)]
    assert frames[: 5 * 4] == per_frame * 5, sink.calls
