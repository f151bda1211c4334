"""Temperature sensitivity from a synthetic campaign: sigma_p recovered, n fitted over Kn, groups.

The campaigns are generated here by ``srm_stand.synthetic_campaign`` (the 0-D ballistics
with the gas-density term, acoustics with mean-pressure shifts in the unstable zones,
sensor noise) and analysed by the per-firing campaign task; the value of sigma_p they must
give back is read from each bag's embedded propellant definition.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import pytest
import yaml

from srm_analysis.campaign_firing import summarise_firing
from srm_analysis.campaign_fit import PAPER_SIGMA_P, fit_group, fit_sensitivity
from srm_stand.bag_io import read_firing_info
from srm_stand.datafiles import load_yaml
from srm_stand.synthetic_campaign import campaign_scenarios, write_campaign


def _rows(out: Path, **kwargs) -> list[dict]:
    plans = campaign_scenarios(**kwargs)
    bags, errors = write_campaign(plans, out, jobs=2)
    assert not errors
    return [summarise_firing(b, elevations=()) for b in bags]


def _generating_sigma_p(row: dict) -> float:
    doc = yaml.safe_load(read_firing_info(row['bag']).definition_yaml)
    return float(doc['propellant']['burning_rate']['sigma_p'])


@pytest.fixture(scope='module')
def campaign(tmp_path_factory) -> list[dict]:
    out = tmp_path_factory.mktemp('campaign')
    return _rows(out, temperatures=[233.0, 263.0, 293.0, 323.0], propellants=['dbp01', 'dbp02'], seed=500)


def test_sigma_p_recovered_within_3_percent(campaign: list[dict]):
    assert all(r['status'] == 'ok' and r['verify'] == 'ok' for r in campaign)
    # the campaign holds UNSTABLE firings with +20-30 % mean-pressure shifts: the plateau must avoid them
    assert any(r['verdict'] == 'UNSTABLE' and r['max_dc_shift_relative'] > 0.1 for r in campaign)
    fits, excluded = fit_sensitivity(campaign)
    assert excluded == []
    assert [(f.motor, f.propellant) for f in fits] == [('sprm01', 'dbp01'), ('sprm01', 'dbp02')]
    for f in fits:
        members = [r for r in campaign if r['propellant'] == f.propellant]
        generating = {_generating_sigma_p(r) for r in members}
        assert len(generating) == 1
        sigma = generating.pop()
        assert f.interval and f.n_source == 'propellant file'
        assert abs(f.sigma_p / sigma - 1.0) < 0.03, (f.propellant, f.sigma_p, sigma)
        assert abs(f.sigma_p - sigma) <= f.sigma_p_ci  # the interval is honest
        # the textbook (1 - n) pi_K misses the gas-density term: further off, and low
        assert f.sigma_p_textbook < f.sigma_p
        assert abs(f.sigma_p_textbook - sigma) > abs(f.sigma_p - sigma)
        # the propellant file and the paper give the same value here
        assert f.sigma_p_file == sigma and f.sigma_p_paper == PAPER_SIGMA_P[f.propellant]
        assert math.isfinite(f.deviation_paper)
        # t_a ~ web / r_b ~ exp(-pi_K T): the action time falls with T_i at about pi_K
        assert -1.5 * f.pi_K < f.action_slope < -0.5 * f.pi_K


def test_fewer_than_three_temperatures_give_no_interval(campaign: list[dict]):
    two = [r for r in campaign if r['propellant'] == 'dbp01' and r['grain_temperature'] in (233.0, 323.0)]
    f = fit_group('sprm01', 'dbp01', two)
    assert not f.interval and math.isfinite(f.sigma_p)
    assert math.isnan(f.sigma_p_ci) and math.isnan(f.pi_K_ci)
    assert 'no confidence interval: 2 grain temperatures (an interval needs at least 3)' in f.message
    one = [r for r in campaign if r['propellant'] == 'dbp01' and r['grain_temperature'] == 233.0]
    f1 = fit_group('sprm01', 'dbp01', one)
    assert math.isnan(f1.sigma_p) and 'cannot fit: 1 grain temperature(s)' in f1.message


def test_n_fitted_when_the_campaign_spans_several_kn(tmp_path: Path):
    rows = _rows(
        tmp_path,
        temperatures=[243.0, 283.0, 313.0],
        propellants=['dbp01'],
        seed=700,
        kn=[300.0, 370.0],
        motor_dir=tmp_path / '.motors',
    )
    (f,) = fit_sensitivity(rows)[0]
    assert f.kn_values == [300.0, 370.0] and f.n_source == 'fitted'
    n_file = float(load_yaml('propellants', 'dbp01')['burning_rate']['n'])
    assert abs(f.n - n_file) < 0.01, f.n
    sigma = _generating_sigma_p(rows[0])
    assert abs(f.sigma_p / sigma - 1.0) < 0.03, f.sigma_p


def test_groups_are_never_fitted_together(campaign: list[dict], tmp_path: Path):
    # a second motor (own data file, another name): its firings form their own group
    motor = load_yaml('motors', 'sprm01')
    motor.pop('_path')
    motor['nozzle']['kn_initial'] = 300.0
    path = tmp_path / 'sprm01b.yaml'
    path.write_text(yaml.safe_dump(motor))
    other = _rows(
        tmp_path / 'b', temperatures=[253.0, 303.0, 323.0], propellants=['dbp01'], motor=str(path), seed=900
    )
    assert {r['motor'] for r in other} == {'sprm01b'}
    fits, _ = fit_sensitivity(campaign + other)
    by = {(f.motor, f.propellant): f for f in fits}
    assert set(by) == {('sprm01', 'dbp01'), ('sprm01', 'dbp02'), ('sprm01b', 'dbp01')}
    assert set(by['sprm01b', 'dbp01'].members) == {r['name'] for r in other}
    assert by['sprm01b', 'dbp01'].kn_values == [300.0]
    for key in (('sprm01', 'dbp01'), ('sprm01b', 'dbp01')):  # each recovers DBP-01's own sigma_p
        assert abs(by[key].sigma_p / by[key].sigma_p_file - 1) < 0.03


def test_unusable_and_duplicate_firings_are_left_out(campaign: list[dict]):
    rows = copy.deepcopy(campaign)
    dup = dict(rows[0], bag='/zz/runs/replayed', name='replayed')  # same samples: a recorder run
    bad = {'bag': '/zz/bad', 'name': 'bad', 'status': 'damaged', 'reason': 'x.mcap: cut', 'verify': 'damaged'}
    nofiring = dict(rows[1], bag='/zz/nofiring', name='nofiring', motor='', fingerprint='other')
    fits, excluded = fit_sensitivity([*rows, dup, bad, nofiring])
    reasons = dict(excluded)
    assert reasons['replayed'].startswith(f'duplicate of {rows[0]["name"]}')
    assert reasons['bad'] == 'damaged: x.mcap: cut'
    assert reasons['nofiring'] == 'motor or propellant unknown (no /stand/firing)'
    assert sum(f.firings for f in fits) == len(campaign)
