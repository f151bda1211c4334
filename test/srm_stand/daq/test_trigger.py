"""Arm/trigger: three back-to-back firings streamed over TCP give three bags with the right content."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from _daq_sink import ListSink, wait_for

from srm_stand.bag_io import Block, read_channels, read_firing_info
from srm_stand.daq.acquisition import Acquisition
from srm_stand.daq.session import RecordStart
from srm_stand.daq.sim import load_source, stream
from srm_stand.daq.trigger import TriggeredRecorder, parse_trigger
from srm_stand.errors import DaqError

ROOT = Path(__file__).resolve().parents[3]
FIRINGS = ('sprm01_288K_nominal', 'sprm01_313K_hf', 'sprm01_233K_violent')


def test_parse_trigger() -> None:
    c = parse_trigger('p_head>0.5MPa')
    assert (c.channel, c.op, c.threshold) == ('p_head', '>', 5e5)
    assert parse_trigger(' thrust >= 2.5kN ').threshold == 2500.0
    assert parse_trigger('p_aft<1e5').threshold == 1e5
    np.testing.assert_array_equal(c.holds(np.array([4e5, 6e5, np.nan])), [False, True, False])
    with pytest.raises(DaqError, match=r"--trigger: 'p_head=3' is not CHANNEL>VALUE\[UNIT\]"):
        parse_trigger('p_head=3')
    with pytest.raises(DaqError, match=r"--trigger: unknown unit 'atm' in 'p>1atm'"):
        parse_trigger('p>1atm')


def _timeline(between: float) -> tuple[np.ndarray, float]:
    """The streamed p_head timeline, computed here from the bags (as daq-sim documents it)."""
    parts = []
    for k, name in enumerate(FIRINGS):
        p = read_channels(ROOT / 'bags' / name)['p_head']
        if k:
            parts.append(np.full(round(between * p.sample_rate), np.nanmedian(p.samples[:100])))
        parts.append(p.samples)
    return np.concatenate(parts), p.sample_rate


def test_three_back_to_back_firings_three_bags(tmp_path: Path) -> None:
    pre, post, between, thr = 0.15, 0.25, 1.0, 0.5e6
    closed = []
    rec = TriggeredRecorder(
        tmp_path / 'campaign',
        parse_trigger('p_head>0.5MPa'),
        pre=pre,
        post=post,
        test_id='T7',
        on_closed=closed.append,
    )
    sink = ListSink()
    acq = Acquisition('tcp://127.0.0.1:0', sink, recorder=rec)
    acq.start()
    try:
        stream([load_source(n) for n in FIRINGS], acq.url, rate=0, between=between)
        wait_for(lambda: len(closed) == 3, timeout=30, what='three firings closed')
    finally:
        acq.stop()
    p, fs = _timeline(between)
    above = p > thr
    # independent expectation: each firing = a run of "above" separated by more than post
    idx = np.flatnonzero(above)
    breaks = np.flatnonzero(np.diff(idx) > post * fs) + 1
    starts = idx[np.r_[0, breaks]]
    ends = idx[np.r_[breaks - 1, len(idx) - 1]] + 1
    assert len(starts) == 3
    bags = sorted((tmp_path / 'campaign').glob('*_T7'))
    assert [b.name for b in bags] == [r.bag.name for r in closed]
    assert len({b.name for b in bags}) == 3
    for k, (r, s, e) in enumerate(zip(closed, starts, ends, strict=True)):
        chans = read_channels(r.bag)
        ph = chans['p_head']
        first = s - round(pre * fs) if s >= round(pre * fs) else 0
        stop = min(len(p), e + math.ceil(post * fs - 1e-6))
        assert ph.first_index == first and not ph.gaps
        np.testing.assert_array_equal(ph.samples, p[first:stop])
        pre_part = ph.samples[: s - first]
        assert len(pre_part) == round(pre * fs) or k == 0
        assert np.all(pre_part <= thr)  # the pre-trigger samples are really from before
        assert chans['thrust'].first_index == first and len(chans['thrust'].samples) == len(ph.samples)
        summary = json.loads(r.summary_path.read_text())
        assert summary['complete'] and summary['samples_missing'] == 0
        assert summary['trigger_time_s'] == pytest.approx(s / fs)
        assert summary['channels']['p_head']['samples'] == stop - first
        assert read_firing_info(r.bag).description.endswith('trigger: p_head>0.5MPa')
    assert rec.state == 'armed'


def _blocks(n: int, fs: float = 1000.0, size: int = 100) -> list[Block]:
    return [
        Block(
            stamp_ns=10**18 + round(k * size / fs * 1e9),
            sensor_id='p',
            frame_id='',
            quantity='pressure',
            unit='Pa',
            sample_rate=fs,
            first_index=k * size,
            samples=np.full(size, 1e5),
        )
        for k in range(n)
    ]


def test_manual_start_stop_and_record_change_closes_incomplete(tmp_path: Path) -> None:
    rec = TriggeredRecorder(tmp_path, None, pre=0.3, post=1.0)
    assert rec.start() == 'no data yet: nothing to record'
    blocks = _blocks(20)
    for b in blocks[:5]:
        rec.feed(b)
    msg = rec.start()
    assert msg.startswith('recording') and rec.state == 'recording'
    for b in blocks[5:12]:
        rec.feed(b)
    assert rec.stop().startswith('stopped') and rec.state == 'armed'
    r = rec.results[0]
    ch = read_channels(r.bag)['p']
    # from (latest sample at start) - pre to the latest sample at stop
    assert ch.first_index == 499 - 300 and ch.first_index + len(ch.samples) == 1200
    assert r.reason == 'manual' and r.complete
    rec.start()
    rec.feed(blocks[12])
    rec.record_start(RecordStart(1, (), rec._record.firing if rec._record else None, 0, 'changed'))
    assert not rec.results[1].complete and 'record 1 started during the firing' in rec.results[1].notes[0]
    assert rec.stop() == 'not recording'
    with pytest.raises(DaqError, match=r"--test-id: 'a b' may hold only"):
        TriggeredRecorder(tmp_path, None, test_id='a b')
    with pytest.raises(DaqError, match=r'--pre: -1 s is not in \[0, 3600\]'):
        TriggeredRecorder(tmp_path, None, pre=-1)
