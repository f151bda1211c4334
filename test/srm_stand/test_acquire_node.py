"""srm acquire / srm run --source over real sockets and real DDS.

* a daq-sim stream of each shipped firing through ``srm run --source`` gives the same
  analysis events and flight summary as ``srm run --bag`` replaying the bag;
* a triggered session of three back-to-back firings gives three bags, three summaries and
  three reports with the right pre-trigger content, and a deliberately lost frame is a
  counted gap in ``/diagnostics``, in the bag, in the summary and in the exit code.
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from srm_stand.bag_io import iter_raw, open_reader, read_channels, typestore

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]
BAGS = ('sprm01_288K_nominal', 'sprm01_313K_hf', 'sprm01_233K_violent', 'sprm01_233K_lf_two_zones')


class Proc:
    """``srm ...`` in a child process, its output collected line by line."""

    def __init__(self, *args: str) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, '-m', 'srm_stand.cli', *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            cwd=ROOT,
            env=os.environ.copy(),
        )
        self.lines: list[str] = []
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip('\n'))

    def wait_line(self, text: str, timeout: float) -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if any(text in ln for ln in self.lines):
                return
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f'no line with {text!r}:\n' + self.text)

    def stop(self, timeout: float = 60.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            rc = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait()
        self._t.join(timeout=5)
        return rc

    @property
    def text(self) -> str:
        return '\n'.join(self.lines)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def _messages(bag: Path, topic: str) -> list[Any]:
    ts = typestore()
    reader = open_reader(bag)
    try:
        return [ts.deserialize_cdr(raw, c.msgtype) for c, _, raw in iter_raw(reader, [topic])]
    finally:
        reader.close()


def _fields(msg: Any) -> dict[str, Any]:
    out = {}
    for name in msg.__dataclass_fields__:
        if name in ('header', '__msgtype__'):
            continue
        v = getattr(msg, name)
        out[name] = (v.sec, v.nanosec) if hasattr(v, 'nanosec') else v
    return out


def _same(a: dict[str, Any], b: dict[str, Any]) -> bool:
    for k, va in a.items():
        vb = b[k]
        if isinstance(va, np.ndarray):
            if not np.array_equal(va, vb, equal_nan=True):
                return False
        elif isinstance(va, float):
            if not (va == vb or (math.isnan(va) and math.isnan(vb)) or math.isclose(va, vb, rel_tol=1e-9)):
                return False
        elif va != vb:
            return False
    return True


def _run_graph(tmp: Path, name: str, *, live: bool) -> Path:
    record = tmp / ('live' if live else 'replay') / name
    if live:
        port = _free_port()
        run = Proc('run', '--source', f'tcp://127.0.0.1:{port}', '--record', str(record))
        try:
            run.wait_line('acquiring from tcp://127.0.0.1:', 90)
            sim = subprocess.run(
                [
                    sys.executable,
                    '-m',
                    'srm_stand.cli',
                    'daq-sim',
                    name,
                    '--to',
                    f'tcp://127.0.0.1:{port}',
                    '--rate',
                    '0',
                ],
                capture_output=True,
                text=True,
                timeout=120,
                cwd=ROOT,
                check=False,
            )
            assert sim.returncode == 0, sim.stderr
            run.wait_line('ended (BYE)', 60)
            time.sleep(3.0)  # analysis closes its events after idle_timeout (1 s); flight summary
        finally:
            rc = run.stop()
    else:
        run = Proc('run', '--bag', name, '--rate', '0', '--record', str(record))
        try:
            run.wait_line('replay finished', 120)
            time.sleep(3.0)
        finally:
            rc = run.stop()
    assert rc == 0, run.text
    return record


def _offline_events(bag: Path) -> list[dict[str, Any]]:
    """The events ``srm analyze`` finds in the bag (the analysis code on the complete record)."""
    from srm_analysis.cli import analyze_bag

    found: list[dict[str, Any]] = []

    def walk(o: Any) -> None:
        if isinstance(o, dict):
            for k, v in o.items():
                if k == 'events' and isinstance(v, list):
                    found.extend(v)
                else:
                    walk(v)
        elif isinstance(o, list):
            for x in o:
                walk(x)

    walk(analyze_bag(bag))
    return found


EVENT_KEYS = (
    'sensor_id',
    'event_id',
    'level',
    'start',
    'end',
    'peak_amplitude_ratio',
    'peak_frequency',
    'peak_time',
    'peak_to_peak',
    'max_dc_shift',
    'nearest_mode',
    'flags',
    'frames',
    'close_reason',
)


@pytest.mark.slow
@pytest.mark.parametrize('name', BAGS)
def test_daq_sim_through_srm_run_source_equals_replay(tmp_path: Path, name: str) -> None:
    replay = _run_graph(tmp_path, name, live=False)
    live = _run_graph(tmp_path, name, live=True)
    ev_l = [_fields(m) for m in _messages(live, '/analysis/events')]
    # the live graph's events are the analysis of the whole bag, field by field
    offline = _offline_events(ROOT / 'bags' / name)
    assert len(ev_l) == len(offline) and offline
    for a, b in zip(offline, ev_l, strict=True):
        assert _same({k: a[k] for k in EVENT_KEYS}, {k: b[k] for k in EVENT_KEYS}), (a, b)
    # ... and those of the replayed graph
    ev_r = [_fields(m) for m in _messages(replay, '/analysis/events')]
    assert len(ev_l) == len(ev_r)
    for a, b in zip(ev_r, ev_l, strict=True):
        assert _same(a, b), (a, b)
    fs_r = [_fields(m) for m in _messages(replay, '/flight/summary')]
    fs_l = [_fields(m) for m in _messages(live, '/flight/summary')]
    assert len(fs_r) == len(fs_l) == 1
    assert _same(fs_r[0], fs_l[0]), (fs_r[0], fs_l[0])
    # the live graph saw every block, as the replay did
    assert len(_messages(live, '/stand/pressure/block')) == len(_messages(replay, '/stand/pressure/block'))


def test_triggered_session_three_bags_reports_and_a_counted_gap(tmp_path: Path) -> None:
    port = _free_port()
    out = tmp_path / 'campaign'
    acq = Proc(
        'acquire',
        '--source',
        f'tcp://127.0.0.1:{port}',
        '--trigger',
        'p_head>0.5MPa',
        '--pre',
        '0.2',
        '--post',
        '0.3',
        '-o',
        str(out),
        '--test-id',
        'T42',
        '--exit-after-session',
    )
    fs = 20_000.0
    try:
        acq.wait_line('acquiring from', 60)
        # frame 300 (record time 3.00-3.01 s) is inside the second firing: deliberately lost
        sim = subprocess.run(
            [
                sys.executable,
                '-m',
                'srm_stand.cli',
                'daq-sim',
                *BAGS[:3],
                '--to',
                f'tcp://127.0.0.1:{port}',
                '--rate',
                '0',
                '--between',
                '1.0',
                '--drop-frames',
                '300',
            ],
            capture_output=True,
            text=True,
            timeout=120,
            cwd=ROOT,
            check=False,
        )
        assert sim.returncode == 0, sim.stderr
        rc = acq.proc.wait(timeout=180)
    finally:
        rc = acq.stop()
    assert rc == 4, acq.text  # samples were lost: the exit code says the session is incomplete
    assert 'gap: p_head record 0: 200 samples missing at index 60000 (lost frames, 1 frame(s))' in acq.text
    summaries = sorted(out.glob('*_T42.json'))
    assert len(summaries) == 3
    s = [json.loads(p.read_text()) for p in summaries]
    assert [x['complete'] for x in s] == [True, False, True]
    assert s[1]['samples_missing'] == 400 and s[1]['gaps'][0]['index'] == 60000
    nxt = read_channels(ROOT / 'bags' / BAGS[1])['p_head'].samples
    streamed = np.concatenate(
        [
            read_channels(ROOT / 'bags' / BAGS[0])['p_head'].samples,
            np.full(round(fs), np.nanmedian(nxt[:100])),
        ]
    )  # daq-sim's quiet fill
    for x in s:
        bag = Path(x['bag'])
        assert (bag.with_name(bag.name + '_report') / 'report.html').is_file()
        ch = read_channels(bag)['p_head']
        trig = round(x['trigger_time_s'] * fs)
        assert ch.first_index == max(0, trig - round(0.2 * fs))
        assert ch.samples[trig - ch.first_index] > 0.5e6
        assert np.all(ch.samples[: trig - ch.first_index] <= 0.5e6)  # pre-trigger: before the trigger
    first = read_channels(Path(s[0]['bag']))['p_head']
    np.testing.assert_array_equal(first.samples, streamed[: len(first.samples)])
    diags = _messages(Path(s[1]['bag']), '/diagnostics')
    assert len(diags) == 2 and {d.status[0].values[0].value for d in diags} == {'200'}
    assert 'acquired' in acq.text and 'INCOMPLETE' in acq.text
