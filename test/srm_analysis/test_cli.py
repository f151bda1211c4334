"""``srm analyze``: offline summary of bags, and the shipped firings' expected verdicts."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from analysis_synth import channel

from srm_analysis.cli import analyze_bag, analyze_main, load_params_file
from srm_stand.bag_io import FiringInfo, write_canonical_bag

ROOT = Path(__file__).resolve().parents[2]
BAGS = ROOT / 'bags'
CONFIG = ROOT / 'src' / 'srm_analysis' / 'config' / 'analysis_node.yaml'


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('cli') / 'zone'
    firing = FiringInfo(motor='sprm01', propellant='dbp01', grain_temperature=288.0, scenario='test_zone')
    return write_canonical_bag(path, [channel()], firing=firing)


def test_json_summary(bag, tmp_path, capsys):
    out = tmp_path / 'summary.json'
    assert analyze_main([str(bag), '--json', '-o', str(out), '--params-file', str(CONFIG)]) == 0
    printed = json.loads(capsys.readouterr().out)
    written = json.loads(out.read_text())
    assert printed == written
    s = written['sensors']['p_head']
    assert len(s['events']) == 1 and s['events'][0]['level_name'] == 'PERTURBED'
    assert s['zones'][0]['nearest_mode'] == 1 and s['zones'][0]['mode_kind'] == 'axial'
    assert written['reference']['kind'] == 'model'
    assert written['predicted_modes'][0] == pytest.approx(259.7, abs=0.1)
    assert written['firing']['scenario'] == 'test_zone'


def test_text_summary_and_overrides(bag, capsys):
    assert (
        analyze_main(
            [
                str(bag),
                '--set',
                'perturbed_threshold=0.05',
                '--set',
                'unstable_threshold=0.1',
                '--reference',
                'none',
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert 'sensor p_head: 0 event(s)' in text and 'reference: none' in text


def test_chunking_gives_the_same_numbers(bag):
    a = analyze_bag(bag, chunk=0.0)
    b = analyze_bag(bag, chunk=2.0)
    for k in ('events', 'max_amplitude_ratio', 'max_dc_shift', 'max_dc_shift_relative', 'mode_tracks'):
        assert a['sensors']['p_head'][k] == b['sensors']['p_head'][k]


@pytest.mark.parametrize(
    ('argv', 'match'),
    [
        (['nosuchbag'], 'srm analyze: nosuchbag: bag not found'),
        (['BAG', '--set', 'hop'], "srm analyze: --set 'hop': expected NAME=VALUE"),
        (['BAG', '--set', 'hysteresis=2'], 'srm analyze: hysteresis = 2.0 is out of range'),
        (['BAG', '--set', 'bogus=1'], r'srm analyze: unknown analysis parameter\(s\): bogus'),
        (['BAG', '--params-file', 'missing.yaml'], 'srm analyze: missing.yaml: cannot read params file'),
        (['BAG', '--set', 'hop=abc'], "srm analyze: analysis parameter hop: expected int, got 'abc'"),
        (['BAG', '--set', 'hop='], 'srm analyze: analysis parameter hop: expected int, got None'),
        (['BAG', '--set', 'window_length=4096.5'], 'analysis parameter window_length: expected int'),
        (['BAG', '--set', 'smoothing_sigma=[1]'], 'analysis parameter smoothing_sigma: expected float'),
    ],
)
def test_errors_are_one_line(bag, capsys, argv, match):
    argv = [str(bag) if a == 'BAG' else a for a in argv]
    assert analyze_main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert err.count('\n') == 0
    assert re.search(match, err), err


def test_a_bag_without_pressure_blocks_is_an_error(tmp_path, capsys):
    import dataclasses

    thrust = dataclasses.replace(channel(duration=0.1), quantity='force', unit='N', sensor_id='thrust')
    path = write_canonical_bag(tmp_path / 'thrust_only', [thrust])
    assert analyze_main([str(path)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count('\n') == 0
    pattern = (
        r'^srm analyze: \S*thrust_only: no pressure topic \(no srm_interfaces/msg/SampleBlock on '
        r'/stand/pressure/block, no FluidPressure, Float64MultiArray, Float32MultiArray or Float64 topic\); '
        r'topics: /stand/thrust/block \[srm_interfaces/msg/SampleBlock\]$'
    )
    assert re.search(pattern, err), err


def test_params_file_errors(tmp_path):
    bad = tmp_path / 'p.yaml'
    bad.write_text('foo: {bar: 1}\n')
    with pytest.raises(Exception, match=r'p.yaml: no analysis_node.ros__parameters section'):
        load_params_file(bad)
    assert load_params_file(CONFIG)['hop_duration'] == 0.0512


def _shipped(name):
    path = BAGS / name
    if not (path / 'metadata.yaml').exists():
        pytest.skip(f'shipped bag {name} not generated')
    return analyze_bag(path)['sensors']['p_head']


def test_shipped_288k_nominal_has_no_event():
    s = _shipped('sprm01_288K_nominal')
    assert s['events'] == []
    assert s['max_amplitude_ratio'] < 0.02


def test_shipped_313k_one_high_frequency_small_amplitude_zone_with_mean_shift():
    s = _shipped('sprm01_313K_hf')
    assert len(s['events']) == 1
    ev = s['events'][0]
    assert ev['level_name'] == 'PERTURBED' and ev['peak_amplitude_ratio'] < 0.05
    assert ev['peak_frequency'] > 100.0 and ev['nearest_mode'] >= 1 and ev['mode_kind'] == 'axial'
    assert 0.5e6 < ev['max_dc_shift'] < 1.5e6  # paper: about 1 MPa


def test_shipped_233k_two_low_frequency_zones_in_the_first_half():
    s = _shipped('sprm01_233K_lf_two_zones')
    assert len(s['events']) == 2
    burn_end = 1.7
    for ev in s['events']:
        assert ev['peak_frequency'] < 100.0 and ev['median_frequency'] < 100.0
        assert ev['end'] < burn_end / 2 + 0.1
    assert s['events'][0]['end'] <= s['events'][1]['start']


@pytest.mark.parametrize(
    'name', ['sprm01_233K_lf_two_zones', 'sprm01_233K_violent', 'sprm01_313K_hf', 'sprm01_288K_nominal']
)
def test_shipped_firings_zones_rates_and_mode_kinds_match_their_scenario(name):
    """Every scenario zone whose limit cycle reaches a threshold is one event; its edges are
    where the scenario's envelope crosses that threshold, its rates the scenario's."""
    import numpy as np

    from srm_stand.acoustics import amplitude_envelope
    from srm_stand.synthetic import load_scenario

    sc = load_scenario(name)
    s = _shipped(name)
    expected = [z for z in sc.zones if z.limit_ptp >= 0.02]
    assert len(s['events']) == len(expected)
    t = np.arange(0.0, 3.0, 1e-5)
    for ev, z in zip(s['events'], expected, strict=True):
        thr = 0.05 if z.limit_ptp >= 0.05 else 0.02
        assert ev['level_name'] == ('UNSTABLE' if thr == 0.05 else 'PERTURBED')
        assert ev['edge_method'] == 'envelope' and ev['edge_threshold'] == thr
        above = t[amplitude_envelope(t, z) >= thr] + sc.pre_trigger  # record time: t = 0 at the first sample
        f0 = ev['median_frequency']
        tol = max(0.01, 1.0 / f0)
        assert abs(ev['start'] - above[0]) <= tol and abs(ev['end'] - above[-1]) <= tol
        assert ev['growth_rate'] == pytest.approx(z.growth_rate, rel=0.10)
        # a 3.2 % zone decays into the noise within 30 ms: 15 % there
        assert ev['decay_rate'] == pytest.approx(z.decay_rate, rel=0.10 if z.limit_ptp >= 2 * thr else 0.15)
        assert ev['limit_amplitude_ratio'] == pytest.approx(z.limit_ptp, rel=0.05)
        if z.mode is None:
            assert ev['mode_kind'] == 'bulk' and ev['nearest_mode'] == 0  # 48 Hz is not the 260 Hz mode 1
        else:
            assert ev['mode_kind'] == 'axial' and ev['nearest_mode'] == z.mode


def test_shipped_233k_violent_unstable_with_large_mean_deviation():
    s = _shipped('sprm01_233K_violent')
    assert any(e['level_name'] == 'UNSTABLE' and abs(e['max_dc_shift_relative']) > 0.30 for e in s['events'])


# ---------------------------------------------------------------- several bags, progress


@pytest.fixture(scope='module')
def runs(bag, tmp_path_factory):
    """A directory holding two copies of the module's bag (``a``, ``b``)."""
    import shutil

    d = tmp_path_factory.mktemp('runs') / 'runs'
    d.mkdir()
    for name in ('a', 'b'):
        shutil.copytree(bag, d / name)
    return d


def _numbers(summary):
    s = summary['sensors']['p_head']
    return [s[k] for k in ('events', 'max_amplitude_ratio', 'max_dc_shift', 'mode_tracks', 'counts')]


def test_several_bags_and_a_directory_in_parallel(bag, runs, tmp_path, capsys):
    out = tmp_path / 'all.json'
    assert analyze_main([str(bag), str(runs), '--json', '-o', str(out), '-j', '2']) == 0
    captured = capsys.readouterr()
    assert captured.err == ''  # stderr is not a terminal here: no progress bar
    printed = json.loads(captured.out)
    assert printed == json.loads(out.read_text())
    # one object keyed by bag path, in argument order (the directory expanded, sorted)
    assert list(printed) == [str(bag), str(runs / 'a'), str(runs / 'b')]
    one = json.loads(json.dumps(analyze_bag(bag), default=float))
    for key, summary in printed.items():
        assert summary['bag'] == key
        assert _numbers(summary) == _numbers(one)  # same numbers as the single-bag analysis


def test_several_bags_text_and_one_job(runs, capsys):
    assert analyze_main([str(runs), '-j', '1', '--reference', 'none']) == 0
    text = capsys.readouterr().out
    assert text.count('sensor p_head: 1 event(s)') == 2
    assert f'bag: {runs / "a"}' in text and f'bag: {runs / "b"}' in text


def test_a_bad_bag_among_several_keeps_the_others(bag, tmp_path, capsys):
    missing = tmp_path / 'nosuchbag'
    assert analyze_main([str(bag), str(missing), '--json']) == 1
    captured = capsys.readouterr()
    assert captured.err.strip() == f'srm analyze: {missing}: bag not found'
    data = json.loads(captured.out)
    assert data[str(missing)] == {'bag': str(missing), 'error': f'{missing}: bag not found'}
    assert len(data[str(bag)]['sensors']['p_head']['events']) == 1


@pytest.mark.parametrize(
    ('argv', 'match'),
    [
        (['EMPTY'], r'srm analyze: .*empty: not a bag directory and holds no bag$'),
        (['BAG', '-j', '-1'], r'srm analyze: --jobs must be >= 0 \(0: all cores\), got -1$'),
    ],
)
def test_several_bags_errors(bag, tmp_path, capsys, argv, match):
    (tmp_path / 'empty').mkdir()
    argv = [{'BAG': str(bag), 'EMPTY': str(tmp_path / 'empty')}.get(a, a) for a in argv]
    assert analyze_main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert re.search(match, err), err


def _run(argv, *, pty_terminal: bool) -> tuple[int, str, str]:
    """``srm analyze`` in a subprocess: on a 120-column pseudo-terminal (everything it printed
    comes back as stdout), or with stdout/stderr captured through pipes."""
    import subprocess
    import sys

    cmd = [sys.executable, '-m', 'srm_analysis.cli', *argv]
    if not pty_terminal:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
        return r.returncode, r.stdout, r.stderr
    from term_util import run_on_pty

    code, out = run_on_pty(cmd, timeout=120)
    return code, out, ''


def test_no_terminal_no_progress_only_errors_on_stderr(bag, runs, tmp_path):
    code, out, err = _run([str(bag), '--json'], pty_terminal=False)
    assert code == 0 and err == ''
    assert json.loads(out)['sensors']['p_head']['events']
    code, out, err = _run([str(runs), str(tmp_path / 'nosuchbag'), '-j', '2'], pty_terminal=False)
    assert code == 1
    assert err == f'srm analyze: {tmp_path / "nosuchbag"}: bag not found\n'
    assert out.count('sensor p_head: 1 event(s)') == 2


def test_progress_bars_on_a_terminal_only(bag, runs):
    code, shown, _ = _run([str(bag)], pty_terminal=True)
    assert code == 0 and 'block/s' in shown and 'sensor p_head: 1 event(s)' in shown
    code, shown, _ = _run([str(runs), '-j', '2'], pty_terminal=True)
    assert code == 0 and 'bag/s' in shown and shown.count('sensor p_head: 1 event(s)') == 2
    code, quiet, _ = _run([str(bag), '--quiet'], pty_terminal=True)
    assert code == 0 and 'block' not in quiet and 'it/s' not in quiet
    assert quiet.lstrip().startswith('bag: ')
    code, quiet, _ = _run([str(runs), '-q', '-j', '2'], pty_terminal=True)
    assert code == 0 and 'bag/s' not in quiet and quiet.lstrip().startswith('bag: ')
