"""Assembler: frames of successive sessions to record blocks; every missing sample counted."""

from __future__ import annotations

import numpy as np
import pytest

from srm_stand.bag_io import Block
from srm_stand.daq.protocol import Bye, ChannelSpec, Data, Hello, Section
from srm_stand.daq.session import Assembler, Gap, Notice, RecordStart, block_topic
from srm_stand.errors import DaqProtocolError

FS = 10_000.0
CH = (
    ChannelSpec('p_head', 'pressure', 'Pa', FS),
    ChannelSpec('thrust', 'force', 'N', FS, dtype='float32'),
    ChannelSpec('acc_x', 'acceleration', 'm/s^2', FS / 2, dtype='int16', scale=0.01),
)


class Clock:
    def __init__(self) -> None:
        self.ns = 1_000_000_000_000

    def __call__(self) -> int:
        return self.ns


def _frame(sid: int, seq: int, k: int, n: int = 100, chans: tuple = CH) -> Data:
    """Frame k of a session: n samples per channel at full rate (half at half rate), value = index."""
    secs = []
    for c, spec in enumerate(chans):
        m = n if spec.sample_rate == FS else n // 2
        first = k * m
        secs.append(Section(c, first, np.arange(first, first + m).astype(spec.np_dtype)))
    return Data(sid, seq, tuple(secs))


def _split(events: list) -> tuple[list[Block], list[Gap], list[Notice], list[RecordStart]]:
    return (
        [e for e in events if isinstance(e, Block)],
        [e for e in events if isinstance(e, Gap)],
        [e for e in events if isinstance(e, Notice)],
        [e for e in events if isinstance(e, RecordStart)],
    )


def test_reblocks_to_block_duration_and_scales_to_si() -> None:
    a = Assembler(block_duration=0.025, clock_ns=Clock())
    ev = a.on_hello(Hello(1, 0, CH, scenario='T9'))
    assert isinstance(ev[0], RecordStart) and ev[0].firing.scenario == 'T9'
    for k in range(7):
        ev += a.on_data(_frame(1, k + 1, k))
    ev += a.on_bye(Bye(1, 8, (700, 700, 350)))
    blocks, gaps, _, _ = _split(ev)
    assert not gaps
    p = [b for b in blocks if b.sensor_id == 'p_head']
    assert [len(b.samples) for b in p] == [250, 250, 200]  # 250 = 25 ms at 10 kHz, rest flushed at BYE
    assert [b.first_index for b in p] == [0, 250, 500]
    np.testing.assert_array_equal(np.concatenate([b.samples for b in p]), np.arange(700))
    acc = np.concatenate([b.samples for b in blocks if b.sensor_id == 'acc_x'])
    np.testing.assert_allclose(acc, np.arange(350) * 0.01)
    assert {block_topic(b.quantity) for b in blocks} == {
        '/stand/pressure/block',
        '/stand/thrust/block',
        '/stand/acceleration/block',
    }
    # receiver-clock stamps: consecutive, 1/rate apart
    assert p[1].stamp_ns - p[0].stamp_ns == round(250 / FS * 1e9)


def test_lost_frames_are_exact_gaps_never_bridged() -> None:
    a = Assembler(block_duration=0, clock_ns=Clock())
    a.on_hello(Hello(1, 0, CH))
    ev = []
    for k in range(10):
        if k in (3, 4, 8):  # lost on the way
            continue
        ev += a.on_data(_frame(1, k + 1, k))
    blocks, gaps, _, _ = _split(ev)
    assert [(g.sensor_id, g.index, g.missing, g.frames) for g in gaps if g.sensor_id == 'p_head'] == [
        ('p_head', 300, 200, 2),
        ('p_head', 800, 100, 1),
    ]
    assert a.frames_lost == 3
    assert a.stats['p_head'].missing == 300 and a.stats['acc_x'].missing == 150
    firsts = [b.first_index for b in blocks if b.sensor_id == 'p_head']
    assert firsts == [0, 100, 200, 500, 600, 700, 900]  # the index jumps: a gap, not a splice


def test_duplicates_dropped_tail_loss_counted() -> None:
    a = Assembler(block_duration=0, clock_ns=Clock())
    a.on_hello(Hello(1, 0, CH))
    for k in range(3):
        a.on_data(_frame(1, k + 1, k))
    blocks, _, _, _ = _split(a.on_data(_frame(1, 2, 1)))  # resent after a reconnect
    assert not blocks and a.frames_duplicate == 1 and a.stats['p_head'].duplicates == 100
    _, gaps, _, _ = _split(a.on_bye(Bye(1, 6, (500, 500, 250))))
    assert [(g.sensor_id, g.missing, g.reason) for g in gaps] == [
        ('p_head', 200, 'tail lost'),
        ('thrust', 200, 'tail lost'),
        ('acc_x', 100, 'tail lost'),
    ]


def test_daq_restart_continues_after_an_estimated_gap() -> None:
    clock = Clock()
    a = Assembler(block_duration=0, clock_ns=clock)
    a.on_hello(Hello(1, 0, CH))
    a.on_data(_frame(1, 1, 0))
    clock.ns += 2 * 10**9  # the DAQ is down for 2 s
    ev = a.on_hello(Hello(2, 0, CH))
    _, _, notes, recs = _split(ev)
    assert not recs and 'DAQ restart' in notes[0].text
    blocks, gaps, _, _ = _split(a.on_data(_frame(2, 1, 0)))
    p = next(g for g in gaps if g.sensor_id == 'p_head')
    assert p.reason == 'daq restart' and p.estimated and p.missing == round((2.0 - 0.01) * FS)
    assert [b.first_index for b in blocks if b.sensor_id == 'p_head'] == [100 + p.missing]


def test_channel_or_rate_change_starts_a_new_record() -> None:
    a = Assembler(block_duration=0, clock_ns=Clock())
    a.on_hello(Hello(1, 0, CH))
    a.on_data(_frame(1, 1, 0))
    other = (ChannelSpec('p_head', 'pressure', 'Pa', 2 * FS),)
    _, _, notes, recs = _split(a.on_hello(Hello(2, 0, other)))
    assert recs[0].record == 1 and 'channel set or rate changed' in notes[0].text
    blocks, _, _, _ = _split(a.on_data(Data(2, 1, (Section(0, 0, np.ones(10)),))))
    assert blocks[0].first_index == 0 and blocks[0].sample_rate == 2 * FS


def test_absurd_index_jump_and_data_without_hello() -> None:
    a = Assembler(block_duration=0, clock_ns=Clock())
    with pytest.raises(DaqProtocolError, match='DATA for session 0x1 without its HELLO'):
        a.on_data(_frame(1, 1, 0))
    a.on_hello(Hello(1, 0, CH))
    a.on_data(_frame(1, 1, 0))
    far = Data(1, 2, (Section(0, 10**12, np.ones(3)),))
    with pytest.raises(DaqProtocolError, match=r"channel 'p_head': sample index jumps by 999999999900"):
        a.on_data(far)
    with pytest.raises(DaqProtocolError, match="'block_duration'"):
        Assembler(block_duration=-1)
