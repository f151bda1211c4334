"""The campaign page and table: CSV, Parquet (and without pyarrow), JSON, and the page in Chromium."""

from __future__ import annotations

import csv
import json
import os
import sys
from pathlib import Path

import pytest
from _chromium import chromium_path, render

from srm_analysis.campaign_firing import summarise_firing
from srm_analysis.campaign_page import events_text, flat_row, write_outputs
from srm_stand.synthetic_campaign import campaign_scenarios, write_campaign


@pytest.fixture(scope='module')
def rows(tmp_path_factory) -> list[dict]:
    out = tmp_path_factory.mktemp('firings')
    plans = campaign_scenarios(
        temperatures=[233.0, 278.0, 323.0], propellants=['dbp01', 'dbp02'], seed=2000, sample_rate=10000.0
    )
    bags, errors = write_campaign(plans, out, jobs=2)
    assert not errors
    got = [summarise_firing(b, elevations=()) for b in bags]  # flights: test_campaign.py
    got.append(summarise_firing(out / 'gone', elevations=()))  # a bag that vanished: listed
    return got


@pytest.fixture(scope='module')
def page(rows: list[dict], tmp_path_factory) -> Path:
    return write_outputs(rows, tmp_path_factory.mktemp('out'), inputs=['lab/'], timing={'summary_s': 1.0})


def test_table_files(rows: list[dict], page: Path):
    out = page.parent
    with (out / 'campaign.csv').open() as f:
        table = list(csv.DictReader(f))
    assert [r['name'] for r in table] == [r['name'] for r in rows]
    assert table[-1]['status'] == 'damaged' and table[-1]['reason'].endswith('gone: bag not found')
    cold = next(r for r in table if r['name'] == 'sprm01_dbp01_233K_r00')
    assert cold['verdict'] == 'UNSTABLE' and cold['events'].startswith('UNSTABLE ')
    assert float(cold['plateau_pressure']) > 1e6 and 'range_45deg' not in cold
    import pyarrow.parquet as pq

    pt = pq.read_table(out / 'campaign.parquet')
    assert pt.num_rows == len(rows) and pt.column_names == list(table[0])
    events = json.loads(pt.column('events').to_pylist()[0])
    assert events == json.loads(json.dumps(rows[0]['events']))
    assert pt.schema.field('plateau_pressure').type == 'double'
    doc = json.loads((out / 'campaign.json').read_text())
    assert len(doc['firings']) == len(rows) and len(doc['sensitivity']) == 2
    with (out / 'sensitivity.csv').open() as f:
        assert [r['propellant'] for r in csv.DictReader(f)] == ['dbp01', 'dbp02']
    for stem in ('plateau_vs_T', 'action_time_vs_T', 'instability_vs_T'):
        assert (out / f'{stem}.png').stat().st_size > 1000 and (out / f'{stem}.csv').is_file()


def test_new_event_fields_drop_in(rows: list[dict]):
    row = dict(rows[0], future_field=1.5)
    row['events'] = [dict(rows[0]['events'][0], kind='axial', growth_rate=120.0)]
    flat = flat_row(row)
    assert flat['future_field'] == 1.5
    assert 'kind axial' in flat['events'] and 'growth 120 1/s' in events_text(row['events'])


def test_without_pyarrow_the_page_says_so(rows: list[dict], tmp_path: Path, monkeypatch):
    monkeypatch.setitem(sys.modules, 'pyarrow', None)  # import pyarrow -> ImportError
    page = write_outputs(rows, tmp_path)
    assert not (tmp_path / 'campaign.parquet').exists()
    assert 'pyarrow is not installed: no campaign.parquet' in page.read_text()


def test_page_content(page: Path):
    text = page.read_text()
    for anchor in ('id="sensitivity"', 'id="firings"', 'id="excluded"', 'id="fig-plateau_vs_T"'):
        assert anchor in text
    assert '<script' not in text and 'http://' not in text and 'https://' not in text
    assert 'gone: bag not found' in text


@pytest.mark.skipif(
    chromium_path() is None and not os.environ.get('CI'),
    reason='chromium not installed (apt-get install chromium)',
)
def test_page_renders_in_headless_chromium(page: Path, tmp_path: Path):
    result = render(page, screenshot=tmp_path / 'shot.png', width=1300, height=1800)
    assert result['errors'] == []
    assert len(result['images']) == 3
    for alt, complete, width, height in result['images']:
        assert complete and width > 300 and height > 200, alt
