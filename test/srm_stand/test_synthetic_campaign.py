"""``srm generate --campaign``: the temperature grid, the zones per temperature, the bags written."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from srm_stand import ballistics
from srm_stand.bag_io import read_channels, read_firing_info
from srm_stand.errors import SyntheticError
from srm_stand.synthetic_campaign import campaign_scenarios, parse_temperatures, zones_for_temperature
from srm_stand.synthetic_cli import main


def test_parse_temperatures():
    assert parse_temperatures('233:323:30') == [233.0, 263.0, 293.0, 323.0]
    assert parse_temperatures('313, 233,288,233') == [233.0, 288.0, 313.0]
    with pytest.raises(SyntheticError, match=r"expected 'T1,T2,...' or 'START:STOP:STEP'"):
        parse_temperatures('cold')
    with pytest.raises(SyntheticError, match='need start <= stop and step > 0'):
        parse_temperatures('233:323:0')
    with pytest.raises(SyntheticError, match='outside the accepted 223-323 K'):
        parse_temperatures('233,400')


def test_zones_follow_the_papers_observations():
    cold, mid, warm = zones_for_temperature(233.0), zones_for_temperature(288.0), zones_for_temperature(313.0)
    assert cold[0]['mode'] == 1 and cold[0]['limit_ptp'] > 0.05 and cold[0]['dc_shift'] > 0.1
    assert mid[0]['limit_ptp'] < 0.02 and 'dc_shift' not in mid[0]
    assert warm[0]['mode'] > 1 and 0.02 < warm[0]['limit_ptp'] < 0.05
    # the violent amplitude falls with the grain temperature
    assert zones_for_temperature(243.0)[0]['limit_ptp'] < cold[0]['limit_ptp']


def test_scenarios_seeds_and_kn_variants(tmp_path: Path):
    plans = campaign_scenarios(
        temperatures=[233.0, 313.0],
        propellants=['dbp01', 'dbp02'],
        repeats=2,
        kn=[300.0, 335.14],
        motor_dir=tmp_path / '.motors',
    )
    assert len(plans) == 2 * 2 * 2 * 2
    assert len({p.name for p in plans}) == len(plans)
    assert len({p.scenario['seed'] for p in plans}) == len(plans)
    variant = next(p for p in plans if '_kn300_' in p.name)
    motor = ballistics.load_motor(variant.scenario['motor'])
    assert motor.kn_initial == 300.0
    assert Path(variant.scenario['motor']).stem == 'sprm01'  # same motor name: fitted together
    with pytest.raises(SyntheticError, match='--repeats must be >= 1'):
        campaign_scenarios(temperatures=[233.0], repeats=0)


def test_generate_campaign_command(tmp_path: Path, capsys):
    out = tmp_path / 'camp'
    assert (
        main(
            [
                '--campaign',
                '--out',
                str(out),
                '--temperatures',
                '233,313',
                '--propellants',
                'dbp02',
                '--sample-rate',
                '10000',
                '-j',
                '1',
            ]
        )
        == 0
    )
    bags = sorted(p for p in out.iterdir() if not p.name.startswith('.'))
    assert [b.name for b in bags] == ['sprm01_dbp02_233K_r00', 'sprm01_dbp02_313K_r00']
    firing = read_firing_info(bags[1])
    assert (firing.motor, firing.propellant, firing.grain_temperature) == ('sprm01', 'dbp02', 313.0)
    ch = read_channels(bags[1])['p_head']
    assert ch.sample_rate == 10000.0
    # the bag embeds the generating propellant file (sigma_p the campaign analysis must recover)
    assert yaml.safe_load(firing.definition_yaml)['propellant']['burning_rate']['sigma_p'] == 0.0028
    assert (out / '.scenarios' / 'sprm01_dbp02_313K_r00.yaml').is_file()
    # an existing bag is not replaced without --force
    assert (
        main(
            [
                '--campaign',
                '--out',
                str(out),
                '--temperatures',
                '233',
                '--propellants',
                'dbp02',
                '--sample-rate',
                '10000',
                '-j',
                '1',
            ]
        )
        == 1
    )
    assert 'bag exists (use --force to replace it)' in capsys.readouterr().err
    # a campaign never goes into the shipped bags/
    assert main(['--campaign']) == 2
    assert '--campaign needs --out DIR' in capsys.readouterr().err
