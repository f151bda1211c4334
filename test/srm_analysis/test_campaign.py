"""``srm campaign``: discovery, the command end to end, the process pool and a Dask LocalCluster."""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import sys
from pathlib import Path

import pytest

from srm_analysis.campaign import CampaignError, discover_bags, main, report_dir_name, run_campaign
from srm_stand.synthetic_campaign import campaign_scenarios, write_campaign


@pytest.fixture(scope='module')
def tree(tmp_path_factory) -> dict[str, Path]:
    """A lab folder: firings at two levels, a cut bag, a leftover import, a stray file."""
    root = tmp_path_factory.mktemp('lab')
    plans = campaign_scenarios(
        temperatures=[243.0, 283.0, 313.0], propellants=['dbp02'], seed=1400, sample_rate=10000.0
    )
    bags, errors = write_campaign(plans, root / 'winter', jobs=2)
    assert not errors
    deeper = root / 'summer' / 'day2'
    deeper.mkdir(parents=True)
    moved = deeper / bags[-1].name
    shutil.move(str(bags[-1]), moved)
    cut = root / 'summer' / 'cut_run'
    shutil.copytree(bags[0], cut)
    (mcap,) = cut.glob('*.mcap')
    os.truncate(mcap, mcap.stat().st_size // 3)
    leftover = root / 'winter' / f'.{bags[0].name}.importing-4242'
    shutil.copytree(bags[0], leftover / 'partial')
    (root / 'notes.txt').write_text('not a bag\n')
    return {'root': root, 'first': bags[0], 'second': bags[1], 'moved': moved, 'cut': cut}


def test_discovery(tree: dict[str, Path]):
    found = discover_bags([tree['root']])
    assert found == sorted([tree['first'], tree['second'], tree['moved'], tree['cut']], key=str)
    # a bag named directly, twice, and its .mcap file
    (mcap,) = tree['first'].glob('*.mcap')
    assert discover_bags([tree['first'], tree['first']]) == [tree['first']]
    assert discover_bags([mcap]) == [mcap]
    with pytest.raises(CampaignError, match='nowhere: not found'):
        discover_bags([tree['root'] / 'nowhere'])
    with pytest.raises(CampaignError, match=r'notes.txt: not a bag \(a bag directory, .mcap or .db3 file'):
        discover_bags([tree['root'] / 'notes.txt'])
    assert report_dir_name(tree['moved'], [tree['root']]) == f'summer__day2__{tree["moved"].name}'


def test_reports_of_same_named_firings_do_not_collide(tree: dict[str, Path], tmp_path: Path):
    for lab in ('a', 'b'):
        shutil.copytree(tree['first'], tmp_path / lab / 'firing')
    out = tmp_path / 'out'
    assert main([str(tmp_path / 'a'), str(tmp_path / 'b'), '-o', str(out), '-q', '--elevations', 'none']) == 0
    rows = json.loads((out / 'campaign.json').read_text())['firings']
    assert sorted(r['report'] for r in rows) == [
        'reports/firing/report.html',
        'reports/firing__2/report.html',
    ]
    assert all((out / r['report']).is_file() for r in rows)


def _canonical(rows: list[dict]) -> str:
    """Rows as sorted JSON, floats to 12 significant digits: the analysis' FFTs and einsum can
    round the last bits of a decay rate differently in another process (seen: 1e-14 relative)."""

    def fix(v):
        if isinstance(v, float) and math.isnan(v):
            return 'nan'
        if isinstance(v, float):
            return float(f'{v:.12g}')
        if isinstance(v, dict):
            return {k: fix(x) for k, x in v.items()}
        if isinstance(v, list):
            return [fix(x) for x in v]
        return v

    return json.dumps([fix(r) for r in rows], sort_keys=True)


@pytest.mark.slow
def test_command_end_to_end(tree: dict[str, Path], tmp_path: Path, capsys):
    out = tmp_path / 'out'
    code = main([str(tree['root']), '-o', str(out), '-q', '--elevations', '45'])
    captured = capsys.readouterr()
    assert code == 3  # written, but one firing listed as not usable
    assert f'srm campaign: {tree["cut"]}: damaged: {tree["cut"]}: DAMAGED' in captured.err
    assert 'srm campaign: 1 of 4 firing(s) listed as not usable' in captured.err
    assert captured.out.strip() == str(out / 'index.html')
    with (out / 'campaign.csv').open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4
    by = {r['name']: r for r in rows}
    assert by['cut_run']['status'] == 'damaged' and by['cut_run']['reason']
    good = [r for r in rows if r['status'] == 'ok']
    assert {float(r['grain_temperature']) for r in good} == {243.0, 283.0, 313.0}
    assert all(float(r['range_45deg']) > 1000 for r in good) and 'range_20deg' not in rows[0]
    # each usable firing links to its own report, written beside the page
    doc = json.loads((out / 'campaign.json').read_text())
    for r in doc['firings']:
        if r['status'] == 'ok':
            assert (out / r['report']).is_file() and r['report'].startswith('reports/')
            assert f'href="{r["report"]}"' in (out / 'index.html').read_text()
        else:
            assert 'report' not in r
    (fit,) = doc['sensitivity']
    assert (fit['motor'], fit['propellant'], fit['firings']) == ('sprm01', 'dbp02', 3)
    assert abs(fit['sigma_p'] / fit['sigma_p_file'] - 1) < 0.03
    assert doc['excluded'][0]['name'] == 'cut_run'


def test_fatal_errors(tmp_path: Path, capsys):
    (tmp_path / 'empty').mkdir()
    assert main([str(tmp_path / 'empty'), '-o', str(tmp_path / 'o'), '-q']) == 1
    assert 'srm campaign: no bag found under' in capsys.readouterr().err
    assert main([str(tmp_path / 'nothing'), '-o', str(tmp_path / 'o'), '-q']) == 1
    assert 'nothing: not found' in capsys.readouterr().err
    assert main([str(tmp_path), '-o', str(tmp_path / 'o'), '--elevations', '95', '-q']) == 1
    assert '--elevations: 95 deg is not in (0, 90)' in capsys.readouterr().err
    assert main([str(tmp_path), '-o', str(tmp_path / 'o'), '--dask', 'local:zero', '-q']) == 1
    assert "--dask 'local:zero': expected local:N with N >= 1 workers" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([str(tmp_path), '-o', str(tmp_path / 'o'), '--workers', '2', '--dask', 'local:2'])


def test_ranges_are_those_of_srm_fly(tree: dict[str, Path], monkeypatch):
    """The batched flights (two tasks of FLIGHT_CHUNK firings here) give srm fly's ranges."""
    import warnings

    from srm_analysis import campaign
    from srm_flight.cli import fly

    monkeypatch.setattr(campaign, 'FLIGHT_CHUNK', 2)
    rows = run_campaign(discover_bags([tree['root']]), workers=2)  # default: 45 and 20 deg
    ok = [r for r in rows if r['status'] == 'ok']
    assert len(ok) == 3
    for r in ok:
        for el in (45.0, 20.0):
            with warnings.catch_warnings():
                warnings.simplefilter('ignore')
                want = fly(r['bag'], el).summary.contract()['range_m']
            assert abs(r[f'range_{el:g}deg'] / want - 1.0) < 1e-9, (r['bag'], el)
    bad = [r for r in rows if r['status'] != 'ok']
    assert len(bad) == 1 and 'range_45deg' not in bad[0]


@pytest.mark.slow
def test_dask_local_cluster_gives_the_local_result(tree: dict[str, Path]):
    # the process pool of the same tasks is what test_command_end_to_end runs (all cores)
    bags = discover_bags([tree['root']])
    options = {'elevations': (20.0,)}
    here = run_campaign(bags, workers=1, options=options)
    dask = run_campaign(bags, dask='local:2', options=options)  # 2 worker processes on loopback
    assert [r['bag'] for r in here] == [str(b) for b in bags]
    ok = [r for r in here if r['status'] == 'ok']
    assert len(ok) == 3 and all(r['range_20deg'] > 1000 for r in ok)
    assert _canonical(dask) == _canonical(here)
    # an existing cluster, by its scheduler address (what --dask tcp://host:8786 does)
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, host='127.0.0.1', dashboard_address=None) as cluster:
        remote = run_campaign(bags, dask=cluster.scheduler_address, options={'elevations': ()})
    assert cluster.scheduler_address.startswith('tcp://127.0.0.1:')
    assert _canonical(remote) == _canonical(run_campaign(bags, workers=1, options={'elevations': ()}))


def test_progress_bar_on_a_terminal_only(tree: dict[str, Path], tmp_path: Path):
    from term_util import run_on_pty

    args = [
        sys.executable,
        '-m',
        'srm_analysis.campaign',
        str(tree['first']),
        '--elevations',
        'none',
        '--no-reports',
    ]
    code, shown = run_on_pty([*args, '-o', str(tmp_path / 'a')])
    assert code == 0 and 'firings: 100%' in shown
    code, quiet = run_on_pty([*args, '-o', str(tmp_path / 'b'), '--quiet'])
    assert code == 0 and 'firings:' not in quiet and 'index.html' in quiet


def test_no_reports_links_the_report_beside_the_bag(tree: dict[str, Path], tmp_path: Path):
    lab = tmp_path / 'lab'
    shutil.copytree(tree['first'], lab / 'firing')
    (lab / 'firing_report').mkdir()
    (lab / 'firing_report' / 'report.html').write_text('<!DOCTYPE html><title>made earlier</title>')
    shutil.copytree(tree['second'], lab / 'other')
    out = tmp_path / 'out'
    assert main([str(lab), '-o', str(out), '-q', '--no-reports', '--elevations', 'none']) == 0
    rows = {r['name']: r for r in json.loads((out / 'campaign.json').read_text())['firings']}
    assert rows['firing']['report'] == '../lab/firing_report/report.html'
    assert 'report' not in rows['other']
    assert not (out / 'reports').exists()
