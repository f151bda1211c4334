"""Following growing files: a CSV appended line by line, a TDMS written segment by segment."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from _daq_sink import ListSink, wait_for

from srm_stand.daq.acquisition import Acquisition
from srm_stand.errors import DaqError


def _acq(path: Path, **follow) -> tuple[Acquisition, ListSink]:
    sink = ListSink()
    acq = Acquisition(str(path), sink, block_duration=0, follow_options={'poll_period': 0.02, **follow})
    acq.start()
    return acq, sink


def test_csv_appended_in_pieces_with_a_bad_line(tmp_path: Path) -> None:
    path = tmp_path / 'daq.csv'
    fs = 5000.0
    t = np.arange(3000) / fs
    p = 0.1 + 5.0 * np.sin(2 * np.pi * 3 * t) ** 2  # MPa
    f = 1.2 * p  # kN
    lines = [f'{ti:.7f},{pi:.6f},{fi:.6f}\n' for ti, pi, fi in zip(t, p, f, strict=True)]
    lines[1500] = f'{t[1500]:.7f},oops,{f[1500]:.6f}\n'
    path.write_text('# DAQ preamble\ntime [s],p_head [MPa],thrust [kN]\n')
    acq, sink = _acq(path)
    try:
        with path.open('a') as fh:
            for k in range(0, 3000, 700):
                chunk = ''.join(lines[k : k + 700])
                cut = len(chunk) // 2 if k == 700 else len(chunk)  # a line written in two parts
                fh.write(chunk[:cut])
                fh.flush()
                time.sleep(0.08)
                fh.write(chunk[cut:])
                fh.flush()
        wait_for(lambda: len(sink.samples('p_head')) == 3000, what='3000 followed samples')
    finally:
        acq.stop()
    got = sink.samples('p_head')
    assert np.isnan(got[1500]) and np.isfinite(np.delete(got, 1500)).all()
    np.testing.assert_allclose(np.delete(got, 1500), np.delete(p, 1500) * 1e6, atol=0.51)  # 6 decimals of MPa
    np.testing.assert_allclose(sink.samples('thrust'), f * 1e3, atol=0.00051e3)
    assert sink.records[0].channels[0].sample_rate == pytest.approx(fs)
    errors = sink.texts('error')
    assert len(errors) == 1 and "line 1503: column 'p_head [MPa]': not a number: 'oops'" in errors[0]
    # published as the file grew, in contiguous blocks (one per read: how many depends on
    # when a poll falls between the writer's OS writes, an 8 KiB buffer at a time)
    blocks = [b for b in sink.blocks if b.sensor_id == 'p_head']
    assert len(blocks) >= 2
    assert [b.first_index for b in blocks] == np.cumsum([0] + [len(b.samples) for b in blocks[:-1]]).tolist()
    assert acq.stats()['samples_missing'] == 0


def test_tdms_written_segment_by_segment(tmp_path: Path) -> None:
    from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter

    path = tmp_path / 'run.tdms'
    fs = 10_000.0
    data = 2.0 + np.sin(np.arange(5000) / 50)  # bar
    acq, sink = _acq(path)
    try:
        with TdmsWriter(str(path)) as w:
            for k in range(5):
                seg = data[k * 1000 : (k + 1) * 1000]
                props = {'unit_string': 'bar', 'wf_increment': 1 / fs} if k == 0 else {}
                w.write_segment(
                    [
                        RootObject(),
                        GroupObject('Stand'),
                        ChannelObject('Stand', 'p_head', seg, properties=props),
                    ]
                )
                w._file.flush()
                wait_for(lambda k=k: len(sink.samples('p_head')) == (k + 1) * 1000, what=f'segment {k}')
    finally:
        acq.stop()
    np.testing.assert_allclose(sink.samples('p_head'), data * 1e5)
    assert sink.records[0].channels[0].sample_rate == fs
    assert acq.stats()['samples_missing'] == 0


def test_csv_without_rate_or_unit_is_one_line(tmp_path: Path) -> None:
    path = tmp_path / 'x.csv'
    path.write_text('a,b\n1,2\n3,4\n5,6\n')
    acq, sink = _acq(path)
    try:
        wait_for(lambda: sink.texts('error'), what='error')
    finally:
        acq.stop()
    assert 'no time column (t, time, ...) and no sample_rate given' in sink.texts('error')[0]
    with pytest.raises(DaqError, match=r"'/nonexistent/dir/x.csv'|/nonexistent/dir is not a directory"):
        Acquisition('/nonexistent/dir/x.csv', ListSink())
