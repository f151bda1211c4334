"""Tests of the synthetic firings, the shipped scenarios and bags, and ``srm generate``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy import signal

from srm_stand import ballistics as bl
from srm_stand.bag_io import read_channels, read_firing_info
from srm_stand.datafiles import resolve
from srm_stand.errors import DataFileError
from srm_stand.synthetic import generate, load_scenario, shipped_scenarios, write_firing
from srm_stand.synthetic_cli import main as generate_main

BAGS = Path(__file__).resolve().parents[2] / 'bags'
SHIPPED = ['sprm01_233K_lf_two_zones', 'sprm01_233K_violent', 'sprm01_288K_nominal', 'sprm01_313K_hf']
FS = 20_000.0


def _messages(bag: Path) -> list[tuple[str, int, bytes]]:
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        return [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]


# --------------------------------------------------------------------------- determinism
def test_same_inputs_same_bytes(tmp_path):
    a = write_firing(generate('sprm01_313K_hf'), tmp_path / 'a')
    b = write_firing(generate('sprm01_313K_hf'), tmp_path / 'b')
    ma, mb = _messages(a), _messages(b)
    assert len(ma) > 200
    assert ma == mb
    # a different seed changes the noise, hence the bytes
    data = yaml.safe_load(resolve('scenarios', 'sprm01_313K_hf').read_text())
    data['seed'] += 1
    other = tmp_path / 'other.yaml'
    other.write_text(yaml.safe_dump(data))
    c = write_firing(generate(other), tmp_path / 'c')
    assert _messages(c) != ma


# --------------------------------------------------------------------------- scenarios
def test_shipped_scenarios_load():
    assert shipped_scenarios() == SHIPPED
    for name in SHIPPED:
        sc = load_scenario(name)
        assert sc.name == name
        assert sc.pressure_sensor.sensor_id == 'p_head' and sc.pressure_sensor.sample_rate == FS
        assert sc.load_cell is not None and sc.load_cell.sensor_id == 'thrust'
        assert 223.0 <= sc.grain_temperature <= 323.0


def _edited(tmp_path: Path, edit) -> Path:
    data = yaml.safe_load(resolve('scenarios', 'sprm01_288K_nominal').read_text())
    edit(data)
    out = tmp_path / 'edited.yaml'
    out.write_text(yaml.safe_dump(data))
    return out


@pytest.mark.parametrize(
    ('edit', 'message'),
    [
        (lambda d: d.pop('motor'), r"edited.yaml: missing key 'motor'"),
        (
            lambda d: d.__setitem__('grain_temperature', 350.0),
            r'edited.yaml: grain temperature T_i = 350.0 K outside',
        ),
        (
            lambda d: d['zones'][0].__setitem__('amplitude', 1.0),
            r'edited.yaml: zones\[0\]: unknown key\(s\) amplitude',
        ),
        (
            lambda d: d['zones'][0].__setitem__('end', 0.01),
            r"edited.yaml: zones\[0\]: zone 'residual_axial': need 0",
        ),
        (lambda d: d.__setitem__('seed', 'abc'), r'edited.yaml: key seed must be a non-negative integer'),
        (lambda d: d['sensors']['pressure'].__setitem__('bits', 2), r'edited.yaml: .*bits must be in 8..32'),
        (
            lambda d: d['sensors']['thrust'].__setitem__('sample_rate', 10000.0),
            r'edited.yaml: sensors.thrust.sample_rate must equal',
        ),
        (
            lambda d: d['background'].__setitem__('noise_band', 50),
            r'edited.yaml: key background.noise_band must be',
        ),
        (lambda d: d.__setitem__('zones', {'a': 1}), r'edited.yaml: key zones must be a list'),
    (lambda d: d.__setitem__('zones', [5]), r'edited.yaml: zones\[0\] must be a mapping'),
        (lambda d: d['record'].__setitem__('post_burn', -1.0), r'edited.yaml: keys record.pre_trigger and'),
        (
            lambda d: d['record'].__setitem__('start_time_ns', 'noon'),
            r"edited.yaml: key record.start_time_ns must be a non-negative integer \(ns since the epoch\), "
            r"got 'noon'",
        ),
        (lambda d: d.__setitem__('record', [1]), r'edited.yaml: key record must be a mapping, got \[1\]'),
        (lambda d: d.__setitem__('sensors', 'x'), r"edited.yaml: key sensors must be a mapping, got 'x'"),
    ],
)
def test_bad_scenario_files(tmp_path, edit, message):
    with pytest.raises(DataFileError, match=message):
        load_scenario(_edited(tmp_path, edit))


def test_scenario_without_load_cell(tmp_path):
    fir = generate(_edited(tmp_path, lambda d: d['sensors'].__setitem__('thrust', None)))
    assert [c.sensor_id for c in fir.channels] == ['p_head']


# --------------------------------------------------------------------------- shipped bags
def _bandpassed_ratio(p: np.ndarray, fs: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Independent measurement: 20-1500 Hz Butterworth (zero phase), 50 ms box mean,
    peak-to-peak over 50 ms windows (hop 25 ms) / mean. Returns (t_centre, ratio, mean)."""
    sos = signal.butter(2, [20.0, 1500.0], btype='bandpass', fs=fs, output='sos')
    bp = signal.sosfiltfilt(sos, p)
    w = round(0.05 * fs)
    mean = np.convolve(p, np.ones(w) / w, mode='same')
    starts = np.arange(0, p.size - w, w // 2)
    centre = starts + w // 2
    ratio = np.array([np.ptp(bp[s : s + w]) for s in starts]) / mean[centre]
    return centre / fs, ratio, mean


def _plateau(_t: np.ndarray, mean: np.ndarray) -> tuple[float, float]:
    """Quasi-steady part of the burn: 0.1 s after the rise to 0.15 s before the tail-off."""
    above = np.flatnonzero(mean > 0.5 * mean.max())
    ts = np.arange(mean.size) / FS
    return ts[above[0]] + 0.1, ts[above[-1]] - 0.15


@pytest.fixture(scope='module')
def shipped_bags() -> dict[str, dict]:
    out = {}
    for name in SHIPPED:
        bag = BAGS / name
        if not bag.is_dir():
            pytest.fail(f'{bag} missing: run ./srm generate --all --force')
        out[name] = {'channels': read_channels(bag), 'firing': read_firing_info(bag), 'path': bag}
    return out


@pytest.mark.parametrize('name', SHIPPED)
def test_shipped_bag_channels_and_duration(shipped_bags, name):
    bag = shipped_bags[name]
    ch = bag['channels']
    assert set(ch) == {'p_head', 'thrust'}
    p, F = ch['p_head'], ch['thrust']
    assert (p.unit, p.quantity, F.unit, F.quantity) == ('Pa', 'pressure', 'N', 'force')
    assert p.sample_rate == F.sample_rate == FS
    assert p.gaps == [] and F.gaps == []
    assert len(p.samples) == len(F.samples)
    assert 1.2 < p.duration < 2.5  # burn 1.0-1.8 s plus pre-trigger and tail-off
    assert p.samples.max() < 20e6  # below OVERPRESSURE
    assert 20e3 < F.samples.max() < 60e3
    firing = bag['firing']
    assert firing.scenario == name and firing.motor == 'sprm01' and firing.propellant == 'dbp01'
    assert firing.grain_temperature == float(name.split('_')[1][:-1])
    definition = yaml.safe_load(firing.definition_yaml)
    assert definition['scenario']['name'] == name and definition['motor']['nozzle']['kn_initial'] == 335.14
    size = sum(f.stat().st_size for f in bag['path'].rglob('*') if f.is_file())
    assert size < 10e6
    # the shipped bag is what the current scenario, motor and propellant files generate
    fresh = generate(name)
    for got, shipped in ((fresh.channels[0].samples, p.samples), (fresh.channels[1].samples, F.samples)):
        _assert_same_adc_codes(got, shipped, f'{name} stale: ./srm generate --all --force')


def _assert_same_adc_codes(got: np.ndarray, shipped: np.ndarray, message: str) -> None:
    """The same ADC codes, but for the rare sample whose pre-quantisation value lies within
    rounding of a code boundary: another CPU's vectorised libm (AVX-512 vs AVX2) may round it
    to the neighbouring code. A model or data-file change moves most samples, by many codes."""
    assert got.shape == shipped.shape, message
    lsb = float(np.diff(np.unique(shipped)).min())  # one ADC code
    off = np.abs(got - shipped)
    assert off.max() <= 1.001 * lsb, f'{message} (off by up to {off.max() / lsb:.1f} codes)'
    assert np.count_nonzero(off) <= 0.005 * off.size, f'{message} ({np.count_nonzero(off)} samples differ)'


def test_nominal_is_stable(shipped_bags):
    p = shipped_bags['sprm01_288K_nominal']['channels']['p_head'].samples
    t, ratio, mean = _bandpassed_ratio(p, FS)
    lo, hi = _plateau(t, mean)
    steady = (t > lo) & (t < hi)
    assert steady.sum() > 30
    assert ratio[steady].max() < 0.015  # clearly below the 2 % PERTURBED threshold
    p_eq = float(bl.equilibrium_pressure(bl.load_motor('sprm01'), bl.load_propellant('dbp01'), T_i=288.0))
    ts = np.arange(p.size) / FS
    assert np.median(mean[(ts > lo) & (ts < hi)]) == pytest.approx(p_eq, rel=0.03)


def test_313k_perturbed_zone_with_1mpa_shift(shipped_bags):
    p = shipped_bags['sprm01_313K_hf']['channels']['p_head'].samples
    t, ratio, mean = _bandpassed_ratio(p, FS)
    lo, hi = _plateau(t, mean)
    zone = (t > 0.52) & (t < 0.74)
    quiet = ((t > lo) & (t < 0.38)) | ((t > 0.88) & (t < hi))
    assert np.all((ratio[zone] >= 0.025) & (ratio[zone] <= 0.045))  # PERTURBED, below UNSTABLE
    assert ratio[quiet].max() < 0.015
    ts = np.arange(p.size) / FS
    before = np.median(mean[(ts > lo) & (ts < 0.38)])
    inside = np.median(mean[(ts > 0.6) & (ts < 0.75)])
    assert 0.8e6 < inside - before < 1.2e6  # paper: about 1 MPa
    seg = p[(ts > 0.55) & (ts < 0.75)]
    spec = np.abs(np.fft.rfft((seg - seg.mean()) * np.hanning(seg.size)))
    f_peak = np.fft.rfftfreq(seg.size, 1 / FS)[np.argmax(spec[5:]) + 5]
    f_1 = float(bl.axial_mode_frequencies(bl.load_motor('sprm01'), bl.load_propellant('dbp01'), 1)[0])
    assert f_peak == pytest.approx(f_1, abs=5.0)


def test_233k_two_low_frequency_zones_in_first_half(shipped_bags):
    p = shipped_bags['sprm01_233K_lf_two_zones']['channels']['p_head'].samples
    t, ratio, mean = _bandpassed_ratio(p, FS)
    lo, hi = _plateau(t, mean)
    burn_mid = 0.5 * (lo - 0.1 + hi + 0.15)
    unstable = (ratio >= 0.05) & (t > lo) & (t < hi)
    idx = np.flatnonzero(unstable)
    runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
    assert len(runs) == 2  # two distinct zones
    for run in runs:
        assert t[run[-1]] < burn_mid  # both in the first half of the burn
        assert t[run[-1]] - t[run[0]] >= 0.1
        assert 0.06 <= ratio[run].max() <= 0.12
    assert ratio[runs[0][-1] + 1 : runs[1][0]].min() < 0.02  # calm between them
    assert ratio[(t > burn_mid) & (t < hi)].max() < 0.02
    ts = np.arange(p.size) / FS
    for a, b in ((t[runs[0][0]], t[runs[0][-1]]), (t[runs[1][0]], t[runs[1][-1]])):
        seg = p[(ts > a) & (ts < b)]
        spec = np.abs(np.fft.rfft((seg - seg.mean()) * np.hanning(seg.size)))
        freq = np.fft.rfftfreq(seg.size, 1 / FS)
        assert 40.0 <= freq[np.argmax(spec[2:]) + 2] <= 70.0  # tens of Hz


def test_233k_violent_nonlinear_with_large_dc_shift(shipped_bags):
    p = shipped_bags['sprm01_233K_violent']['channels']['p_head'].samples
    t, ratio, mean = _bandpassed_ratio(p, FS)
    zone = (t > 0.45) & (t < 0.8)
    assert ratio[zone].min() > 0.2  # far above the 5 % UNSTABLE threshold
    p_ref = float(bl.equilibrium_pressure(bl.load_motor('sprm01'), bl.load_propellant('dbp01'), T_i=233.0))
    ts = np.arange(p.size) / FS
    deviation = np.median(mean[(ts > 0.5) & (ts < 0.8)]) / p_ref - 1.0
    assert deviation > 0.30  # paper: more than 30 %
    before = np.median(mean[(ts > 0.12) & (ts < 0.28)]) / p_ref - 1.0
    assert abs(before) < 0.03  # the reference holds outside the zone
    seg = p[(ts > 0.5) & (ts < 0.8)]
    spec = np.abs(np.fft.rfft((seg - seg.mean()) * np.hanning(seg.size)))
    freq = np.fft.rfftfreq(seg.size, 1 / FS)
    f_1 = float(bl.axial_mode_frequencies(bl.load_motor('sprm01'), bl.load_propellant('dbp01'), 1)[0])
    k1 = np.argmax(spec[5:]) + 5
    assert freq[k1] == pytest.approx(f_1, abs=5.0)
    k2 = np.argmin(np.abs(freq - 2 * f_1))
    assert spec[k2 - 3 : k2 + 4].max() > 0.2 * spec[k1]  # steepened wave: strong harmonic


# --------------------------------------------------------------------------- CLI
def test_cli_refuses_overwrite_and_force_replaces(tmp_path, capsys):
    assert generate_main(['sprm01_288K_nominal', '--out', str(tmp_path)]) == 0
    bag = tmp_path / 'sprm01_288K_nominal'
    before = _messages(bag)
    marker = bag / 'marker'
    marker.write_text('old')
    assert generate_main(['sprm01_288K_nominal', '--out', str(tmp_path)]) == 1
    assert 'bag exists (use --force to replace it)' in capsys.readouterr().err
    assert marker.exists()  # untouched
    assert generate_main(['sprm01_288K_nominal', '--out', str(tmp_path), '--force']) == 0
    assert not marker.exists()  # replaced as a whole
    assert _messages(bag) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ['sprm01_288K_nominal']  # no temp dir left
    assert (bag / 'sprm01_288K_nominal.mcap').is_file()


def test_cli_errors(tmp_path, capsys):
    assert generate_main(['--out', str(tmp_path)]) == 2
    assert 'give SCENARIO names/paths or --all' in capsys.readouterr().err
    assert generate_main(['no_such_scenario', '--out', str(tmp_path)]) == 1
    assert "unknown scenario 'no_such_scenario'" in capsys.readouterr().err
    assert generate_main(['--list']) == 0
    assert capsys.readouterr().out.split() == SHIPPED
