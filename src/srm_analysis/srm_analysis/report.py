"""``srm report RUN [RUN ...] [-o DIR]``: a self-contained HTML page of a recorded firing.

A *run* is any rosbag2 directory holding our topics: the MCAP the main command records
(stand, ``/analysis/...`` and ``/flight/...`` topics) or a canonical bag from ``bags/``
(pressure and thrust blocks only). The page shows the firing the way the paper does, and
every figure is written next to it as PNG plus the CSV of the plotted numbers:

1. pressure-time trace with the kernel-smoothed mean, perturbed/unstable zones shaded and
   a zoomed window on the most disturbed zone (paper Figs. 3-5);
2. spectrogram of the chamber pressure with the predicted axial modes f_k = k a / (2 L)
   and the dominant frequency versus time;
3. instability timeline (level, amplitude ratio p2p/p_mean with the thresholds) and the
   event table;
4. predicted QSHOD response at the run's operating point and the response curves for its
   grain temperature (Figs. 18-19);
5. trajectory v, x, y and alpha, omega, phi, theta versus t, and range against the nominal
   reference when one is given (Figs. 23-26).

Sections degrade gracefully: when a run lacks the analysis topics, the analysis is computed
offline with :class:`srm_analysis.pipeline.Analyzer` (the live node's class) and the page
says so; when it lacks ``/flight/*``, the flight is computed from the recorded thrust with
:func:`srm_flight.cli.fly` when srm_flight is available; a section that cannot be made
states why. Images are embedded as base64 PNG: the page needs no network.

Several runs (or a directory of runs) are reported in parallel on all cores
(:class:`concurrent.futures.ProcessPoolExecutor`); progress bars (tqdm) on a terminal,
silent with ``--quiet`` or when stderr is not a terminal.
"""

from __future__ import annotations

import argparse
import base64
import csv
import html
import io
import json
import math
import os
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from srm_analysis.detection import LEVEL_NAMES
from srm_analysis.errors import AnalysisError, ReportError
from srm_analysis.pipeline import AnalysisConfig
from srm_stand import topics

__all__ = [
    'PAGE_CSS',
    'Figure',
    'RunData',
    'figure_html',
    'find_runs',
    'load_run',
    'main',
    'make_report',
    'note_html',
    'save_figure',
]

STATUS_TOPIC = topics.ANALYSIS_STATUS.name
EVENTS_TOPIC = topics.ANALYSIS_EVENTS.name
SPECTRUM_TOPIC = topics.ANALYSIS_SPECTRUM.name
RESPONSE_TOPIC = topics.ANALYSIS_RESPONSE.name
FLIGHT_STATE_TOPIC = topics.FLIGHT_STATE.name
FLIGHT_SUMMARY_TOPIC = topics.FLIGHT_SUMMARY.name
_DEFAULTS = AnalysisConfig()
_LEVEL_COLOURS = {1: '#f2c744', 2: '#d9534f'}
_FLIGHT_FIELDS = ('t', 'x', 'y', 'v', 'mach', 'alpha', 'omega', 'phi', 'theta', 'mass', 'thrust')
_STATUS_FIELDS = (
    'time',
    'level',
    'flags',
    'armed',
    'dominant_frequency',
    'dominant_amplitude',
    'amplitude_ratio',
    'peak_to_peak',
    'rms',
    'mean_pressure',
    'reference_pressure',
    'dc_shift',
    'dc_shift_relative',
)
_EVENT_FIELDS = (
    'sensor_id',
    'event_id',
    'level',
    'start',
    'end',
    'peak_amplitude_ratio',
    'peak_time',
    'peak_frequency',
    'peak_to_peak',
    'mean_pressure_at_peak',
    'median_frequency',
    'max_dc_shift',
    'max_dc_shift_relative',
    'nearest_mode',
    'nearest_mode_frequency',
    'flags',
    'frames',
    'close_reason',
    # appended by issue 10 (absent from runs recorded before: None)
    'edge_method',
    'growth_rate',
    'decay_rate',
    'limit_amplitude_ratio',
    'frequency_drift',
    'mode_kind',
)


# --------------------------------------------------------------------------- reading


@dataclass
class RunData:
    """What a run holds (arrays in SI units; record time t = 0 at the first pressure sample)."""

    path: Path
    topics: dict[str, str] = field(default_factory=dict)
    channels: dict[str, Any] = field(default_factory=dict)  # sensor id -> bag_io.Channel
    firing: Any = None  # bag_io.FiringInfo or None
    status: dict[str, np.ndarray] = field(default_factory=dict)  # per-frame arrays (one sensor)
    events: list[dict[str, Any]] = field(default_factory=list)
    spectrum: dict[str, Any] = field(default_factory=dict)  # times, freqs, psd (frames x bins)
    response: dict[str, np.ndarray] = field(default_factory=dict)  # per-hop ResponsePrediction arrays
    flight: dict[str, np.ndarray] = field(default_factory=dict)
    flight_summary: dict[str, Any] = field(default_factory=dict)
    analysis_source: str = ''  # 'recorded' or 'offline'
    flight_source: str = ''  # 'recorded', 'offline' or ''
    flight_damage: str = ''  # offline flight over skipped damaged thrust data: why it is INCOMPLETE
    modes: np.ndarray = field(default_factory=lambda: np.empty(0))
    # the analysis defaults until a recorded/offline analysis sets the run's own
    thresholds: tuple[float, float] = (_DEFAULTS.perturbed_threshold, _DEFAULTS.unstable_threshold)
    smoothing_sigma: float = _DEFAULTS.smoothing_sigma
    damaged: list[tuple[float, float]] = field(default_factory=list)  # skipped damaged spans, record time s
    notes: list[str] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.path.name

    def pressure_sensor(self) -> str | None:
        """The chamber-pressure channel shown (``p_head`` if present, else the first pressure one)."""
        ids = [s for s, c in self.channels.items() if c.quantity == 'pressure']
        return 'p_head' if 'p_head' in ids else (ids[0] if ids else None)

    def thrust_sensor(self) -> str | None:
        ids = [s for s, c in self.channels.items() if c.quantity == 'force']
        return ids[0] if ids else None


def _is_bag(path: Path) -> bool:
    # hidden directories (a killed import's '.NAME.importing-PID') are never runs
    return path.is_dir() and not path.name.startswith('.') and (
        (path / 'metadata.yaml').is_file() or any(path.glob('*.mcap')) or any(path.glob('*.db3'))
    )


def find_runs(paths: Sequence[str | Path]) -> list[Path]:
    """Expand the command's arguments: a bag directory is a run; another directory holds runs.

    Raises
    ------
    ReportError
        A path does not exist, or a directory holds no bag.
    """
    runs: list[Path] = []
    for p in map(Path, paths):
        if not p.exists():
            raise ReportError(f'{p}: run not found')
        if _is_bag(p):
            runs.append(p)
            continue
        inner = sorted(q for q in p.iterdir() if _is_bag(q)) if p.is_dir() else []
        if not inner:
            raise ReportError(f'{p}: not a bag directory and holds no bag')
        runs += inner
    return runs


def _fields(msg: Any, names: Sequence[str]) -> dict[str, Any]:
    return {n: getattr(msg, n, None) for n in names}


def load_run(
    path: str | Path, *, skip_damaged: bool = False, pressure_unit: str = 'Pa', plausibility: bool = True
) -> RunData:
    """Read one run: sample channels, firing info and every analysis/flight topic present.

    Damaged data (``srm_stand.errors.DamagedBagError``) is a ReportError naming the span,
    unless ``skip_damaged``: then damaged chunks are skipped (NaN gaps in the channels),
    listed in the notes and shaded in the pressure figure (:attr:`RunData.damaged`).

    Raises
    ------
    ReportError
        Not a readable bag, damaged (without ``skip_damaged``), or no pressure SampleBlock in it.
    """
    from srm_stand.bag_io import conn_typestore, iter_raw, open_reader, read_channels, read_firing_info
    from srm_stand.errors import BagError, DamagedBagError

    path = Path(path)
    run = RunData(path=path)
    damaged: list[Any] | None = [] if skip_damaged else None
    try:
        try:
            run.channels = read_channels(path, damaged=damaged)
        except DamagedBagError:
            raise
        except BagError:
            run.channels = {}
        if not any(c.quantity == 'pressure' for c in run.channels.values()):
            # pressure as standard messages (FluidPressure, Float64[Multi]Array, Float64)
            from srm_stand.pressure_sources import PressureSourceError, read_pressure_channels

            try:
                run.channels.update(
                    read_pressure_channels(path, unit=pressure_unit, plausibility=plausibility)
                )
            except PressureSourceError as exc:
                if 'no pressure topic' not in str(exc):
                    raise
                listing = str(exc).rpartition('topics: ')[2]
                raise ReportError(
                    f'{path}: no FluidPressure, Float64MultiArray, Float32MultiArray or Float64 topic '
                    f'(topics: {listing}) and no pressure channel on /stand/pressure/block'
                ) from None
            run.notes.append(
                'pressure read from standard messages (srm_stand.pressure_sources): '
                + ', '.join(sorted(run.channels))
            )
        run.firing = read_firing_info(path, skip_damaged=skip_damaged)
        reader = open_reader(path)
    except BagError as exc:
        raise ReportError(str(exc)) from None
    if run.pressure_sensor() is None:
        raise ReportError(f'{path}: no pressure channel on /stand/pressure/block')
    wanted = {
        STATUS_TOPIC,
        EVENTS_TOPIC,
        SPECTRUM_TOPIC,
        RESPONSE_TOPIC,
        FLIGHT_STATE_TOPIC,
        FLIGHT_SUMMARY_TOPIC,
    }
    status_rows: list[dict[str, Any]] = []
    spectra: list[tuple[float, float, Any]] = []
    response_rows: list[dict[str, Any]] = []
    flight_rows: list[dict[str, Any]] = []
    sensor = run.pressure_sensor()
    try:
        run.topics = {c.topic: c.msgtype for c in reader.connections}
        for conn, _, raw in iter_raw(reader, wanted, on_damage=None if damaged is None else damaged.append):
            ts = conn_typestore(conn)  # the schema the run was recorded with (an older run still reports)
            if conn.msgtype not in ts.types:
                continue
            msg = ts.deserialize_cdr(raw, conn.msgtype)
            if conn.topic == STATUS_TOPIC:
                if msg.sensor_id == sensor and msg.frame_index >= 0:
                    status_rows.append(_fields(msg, _STATUS_FIELDS))
            elif conn.topic == EVENTS_TOPIC:
                run.events.append(_fields(msg, _EVENT_FIELDS))
            elif conn.topic == SPECTRUM_TOPIC:
                if msg.sensor_id == sensor:
                    spectra.append((msg.time, msg.bin_spacing, np.asarray(msg.psd, dtype=np.float64)))
            elif conn.topic == RESPONSE_TOPIC:
                response_rows.append(
                    {
                        n: getattr(msg, n, math.nan)
                        for n in (
                            'grain_temperature',
                            'p_mean',
                            'f_dominant',
                            'omega_dimless',
                            'amplitude_ratio',
                            'p_ratio',
                            'r_lin_re',
                            'r_lin_im',
                            'r_nl_re',
                            'r_nl_im',
                            'burning_rate',
                            'surface_temperature',
                        )
                    }
                    | {
                        't': msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9,
                        'propellant': msg.propellant,
                    }
                )
            elif conn.topic == FLIGHT_STATE_TOPIC:
                flight_rows.append(_fields(msg, _FLIGHT_FIELDS))
            elif conn.topic == FLIGHT_SUMMARY_TOPIC:
                run.flight_summary = {n: getattr(msg, n) for n in msg.__dataclass_fields__ if n != 'header'}
    except DamagedBagError as exc:  # never a report from damaged bytes without --skip-damaged
        raise ReportError(str(exc)) from None
    except Exception as exc:  # a truncated or corrupt bag: keep what was read
        run.notes.append(f'{path}: reading stopped early ({type(exc).__name__}: {exc})')
    finally:
        reader.close()
    if damaged:
        t0 = run.channels[run.pressure_sensor()].t0_ns
        for span in damaged:
            a = 0.0 if span.start_ns is None else (span.start_ns - t0) / 1e9
            b = a if span.end_ns is None else (span.end_ns - t0) / 1e9
            run.damaged.append((a, b))
            run.notes.append(f'DAMAGED, skipped (a gap, shaded grey): {span.describe(t0)}')
    if status_rows:
        run.status = {k: np.array([r[k] for r in status_rows]) for k in _STATUS_FIELDS}
        run.analysis_source = 'recorded'
    if spectra:
        n = min(len(s[2]) for s in spectra)
        run.spectrum = {
            'times': np.array([s[0] for s in spectra]),
            'freqs': np.arange(n) * spectra[0][1],
            'psd': np.vstack([s[2][:n] for s in spectra]),
        }
    if response_rows:
        run.response = {
            k: np.array([r[k] for r in response_rows]) for k in response_rows[0] if k != 'propellant'
        }
        run.response['propellant'] = response_rows[-1]['propellant']
    if flight_rows:
        run.flight = {k: np.array([r[k] for r in flight_rows]) for k in _FLIGHT_FIELDS}
        run.flight_source = 'recorded'
    return run


# --------------------------------------------------------------------------- offline analysis


def _offline_analysis(run: RunData) -> None:
    """Fill statuses and events with the live node's Analyzer when the run has none recorded."""
    from srm_analysis.pipeline import Analyzer, build_modes, build_reference
    from srm_stand.bag_io import split_blocks

    cfg = AnalysisConfig()
    f = run.firing
    motor, prop = (f.motor, f.propellant) if f else ('', '')
    t_i = float(f.grain_temperature) if f else math.nan
    modes, notes = build_modes(motor, prop, n_modes=cfg.n_modes)
    run.modes = modes
    run.thresholds = (cfg.perturbed_threshold, cfg.unstable_threshold)
    run.smoothing_sigma = cfg.smoothing_sigma
    if run.status:
        run.notes += notes
        return
    ref, notes2 = build_reference('model', motor=motor, propellant=prop, grain_temperature=t_i, config=cfg)
    run.notes += notes + notes2
    analyzer = Analyzer(cfg, reference=ref, modes=modes, keep_psd=False)
    ch = run.channels[run.pressure_sensor()]
    rows = []
    # 1 s pieces: the streaming analysis does not depend on block boundaries (srm analyze does the same).
    for block in split_blocks(ch, max(1, round(ch.sample_rate))):
        res = analyzer.feed(block)
        rows += [s for s in res.statuses if s.frame_index >= 0]
    analyzer.finish('end_of_data')
    summary = analyzer.summary()['sensors'].get(ch.sensor_id, {})
    run.events = [{k: e.get(k) for k in _EVENT_FIELDS} for e in summary.get('events', [])]
    if rows:
        run.status = {k: np.array([getattr(r, k) for r in rows]) for k in _STATUS_FIELDS}
    run.analysis_source = 'offline'


def _offline_flight(run: RunData, *, elevation: float, reference: Path | None) -> None:
    if run.flight and not reference:
        return
    try:
        from srm_flight.cli import damage_lines, fly, fly_curve
    except ImportError:
        run.notes.append('srm_flight is not installed: no trajectory computed')
        return
    nominal = None
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        try:
            if not run.flight:
                # a run read with --skip-damaged flies around the damaged data, and says so
                r, curve = fly_curve(str(run.path), elevation, damaged=[] if run.damaged else None)
                if curve.damage is not None and curve.damage.in_burn:
                    run.flight_damage = damage_lines(r, curve.damage)[0].strip()
                run.flight = {
                    k: getattr(r, k)
                    for k in ('t', 'x', 'y', 'v', 'mach', 'alpha', 'omega', 'phi', 'theta', 'thrust')
                }
                run.flight_summary = {**r.summary.contract(), 'elevation': math.radians(elevation)}
                run.flight_source = 'offline'
            if reference is not None:
                nominal = fly(str(reference), elevation)
        except Exception as exc:  # flight errors are one-line ValueErrors naming the input
            run.notes.append(f'trajectory not computed: {exc}'.splitlines()[0])
            return
    if nominal is not None:
        run.flight_summary['nominal'] = {**nominal.summary.contract(), 'source': str(reference)}
        run.flight_summary['nominal_traj'] = {k: getattr(nominal, k) for k in ('t', 'x', 'y', 'v')}


# --------------------------------------------------------------------------- figures


@dataclass
class Figure:
    """One figure of the page: PNG bytes and the CSV file beside it."""

    stem: str
    title: str
    caption: str
    png: bytes


def save_figure(fig: Any, out: Path, stem: str, header: Sequence[str], rows: Any, *, dpi: int = 100) -> bytes:
    """Write ``fig`` to ``out/STEM.png`` (closed; its PNG bytes returned) and its data, ``header``
    then ``rows``, to ``out/STEM.csv`` (the report's and the campaign page's figures)."""
    buf = io.BytesIO()
    fig.savefig(buf, format='png', dpi=dpi)
    import matplotlib.pyplot as plt

    plt.close(fig)
    data = buf.getvalue()
    (out / f'{stem}.png').write_bytes(data)
    with (out / f'{stem}.csv').open('w', newline='') as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    return data


_save = save_figure


def _decimate(t: np.ndarray, *ys: np.ndarray, max_points: int = 20000) -> list[np.ndarray]:
    step = max(1, len(t) // max_points)
    return [t[::step], *(y[::step] for y in ys)]


def _shade(ax: Any, events: Sequence[dict[str, Any]]) -> None:
    for e in events:
        end = e['end'] if e['end'] is not None and math.isfinite(e['end']) else e['start']
        ax.axvspan(e['start'], end, color=_LEVEL_COLOURS.get(int(e['level']), '#f2c744'), alpha=0.35, lw=0)


def fig_pressure(run: RunData, out: Path) -> list[Figure]:
    """Pressure trace with smoothed mean and zones; zoom on the most disturbed zone (Figs. 3-5)."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    from srm_analysis.smoothing import smooth_series

    ch = run.channels[run.pressure_sensor()]
    t = ch.time()
    p = ch.samples
    valid = np.isfinite(p)
    filled = np.where(valid, p, np.interp(t, t[valid], p[valid]) if valid.any() else 0.0)
    mean = smooth_series(filled, sigma=run.smoothing_sigma, fs=ch.sample_rate)
    td, pd, md = _decimate(t, p, mean)
    fig, ax = plt.subplots(figsize=(10, 4.2), layout='constrained')
    raw_label = f'{ch.sensor_id} (raw, {ch.sample_rate / 1e3:g} kHz)'
    ax.plot(td, pd / 1e6, lw=0.5, color='#4a6fa5', label=raw_label)
    ax.plot(
        td,
        md / 1e6,
        lw=1.6,
        color='k',
        label=f'kernel-smoothed mean (Gaussian, sigma {run.smoothing_sigma:g} s)',
    )
    _shade(ax, run.events)
    for a, b in run.damaged:  # skipped damaged data (--skip-damaged)
        ax.axvspan(a, b, color='#888888', alpha=0.45, lw=0, hatch='//')
    handles, _ = ax.get_legend_handles_labels()
    handles += [
        Patch(color=_LEVEL_COLOURS[1], alpha=0.35, label='PERTURBED zone'),
        Patch(color=_LEVEL_COLOURS[2], alpha=0.35, label='UNSTABLE zone'),
    ]
    if run.damaged:
        handles.append(Patch(color='#888888', alpha=0.45, label='damaged data, skipped'))
    ax.legend(handles=handles, loc='lower center', fontsize=8)
    ax.set(xlabel='t [s]', ylabel='p [MPa]', title=f'{run.name}: chamber pressure')
    ax.grid(alpha=0.3)
    figs = [
        Figure(
            'pressure',
            'Pressure-time trace',
            'Raw pressure and kernel-smoothed mean; shaded: perturbed (yellow) and unstable (red) '
            'zones from the instability events (paper Figs. 3-5).',
            _save(fig, out, 'pressure', ['t_s', 'p_Pa', 'p_mean_Pa'], zip(td, pd, md, strict=False)),
        )
    ]
    if run.events:
        worst = max(run.events, key=lambda e: e['peak_amplitude_ratio'] or 0.0)
        # The middle of the zone, where the oscillation is developed: the peak frame often sits at
        # the zone's start (its amplitude window is centred, so it sees the growth early).
        end = worst['end'] if math.isfinite(worst['end'] or math.nan) else worst['start']
        centre = 0.5 * (worst['start'] + end)
        half = 0.1
        sel = (t >= centre - half) & (t <= centre + half)
        fig, ax = plt.subplots(figsize=(10, 3.6), layout='constrained')
        ax.plot(t[sel], p[sel] / 1e6, lw=0.7, color='#4a6fa5', label=ch.sensor_id)
        ax.plot(t[sel], mean[sel] / 1e6, lw=1.6, color='k', label='smoothed mean')
        ax.set(
            xlabel='t [s]',
            ylabel='p [MPa]',
            title=f'detail: event {worst["event_id"]} ({LEVEL_NAMES[int(worst["level"])]}), peak p2p/p_mean '
            f'{100 * worst["peak_amplitude_ratio"]:.1f} % at {worst["peak_frequency"]:.0f} Hz',
        )
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        figs.append(
            Figure(
                'pressure_detail',
                'Detail of the most disturbed zone',
                f'{2 * half * 1e3:.0f} ms around the middle of event {worst["event_id"]} '
                f'(t = {centre:.3f} s), at full sample rate.',
                _save(
                    fig,
                    out,
                    'pressure_detail',
                    ['t_s', 'p_Pa', 'p_mean_Pa'],
                    zip(t[sel], p[sel], mean[sel], strict=False),
                ),
            )
        )
    return figs


def fig_spectrogram(run: RunData, out: Path) -> list[Figure]:
    """Spectrogram with predicted axial modes, and the dominant frequency versus time."""
    import matplotlib.pyplot as plt
    import scipy.signal

    ch = run.channels[run.pressure_sensor()]
    fmax = 1500.0
    if run.spectrum:
        times, freqs, psd = run.spectrum['times'], run.spectrum['freqs'], run.spectrum['psd']
        src = 'recorded /analysis/spectrum'
    else:
        x = np.nan_to_num(ch.samples - np.nanmean(ch.samples))
        # the analysis' window and hop (durations) at this channel's rate
        rated, _ = AnalysisConfig().for_rate(ch.sample_rate)
        n, hop = rated.window_length, rated.hop
        freqs, times, psd_t = scipy.signal.spectrogram(
            x,
            fs=ch.sample_rate,
            window='hann',
            nperseg=n,
            noverlap=n - hop,
            detrend='linear',
            scaling='density',
        )
        psd = psd_t.T
        src = f'offline STFT, Hann {n / ch.sample_rate:.4g} s, hop {hop / ch.sample_rate:.4g} s'
    keep = freqs <= fmax
    db = 10 * np.log10(np.maximum(psd[:, keep], np.finfo(float).tiny))
    fig, (ax, ax2) = plt.subplots(
        2, 1, figsize=(10, 6.4), sharex=True, layout='constrained', gridspec_kw={'height_ratios': [2, 1]}
    )
    vmax = float(np.nanpercentile(db, 99.5)) if db.size else 0.0
    mesh = ax.pcolormesh(times, freqs[keep], db.T, shading='nearest', cmap='magma', vmin=vmax - 60, vmax=vmax)
    fig.colorbar(mesh, ax=ax, label='PSD [dB re 1 Pa²/Hz]')
    for k, fk in enumerate(run.modes, 1):
        if fk <= fmax:
            ax.axhline(fk, color='c', ls='--', lw=0.9)
            ax.text(
                times[0] if len(times) else 0, fk, f' f{k} = {fk:.0f} Hz', color='c', va='bottom', fontsize=8
            )
    ax.set(ylabel='f [Hz]', title=f'{run.name}: spectrogram of {ch.sensor_id} ({src})')
    rows: list[tuple[float, ...]] = []
    if run.status:
        st = run.status
        ok = np.isfinite(st['dominant_frequency'])
        ax2.plot(
            st['time'][ok], st['dominant_frequency'][ok], '.', ms=3, color='#333', label='dominant frequency'
        )
        armed = ok & st['armed'].astype(bool)
        ax2.plot(
            st['time'][armed],
            st['dominant_frequency'][armed],
            '.',
            ms=4,
            color='#d9534f',
            label='detection armed',
        )
        rows = list(zip(st['time'], st['dominant_frequency'], st['dominant_amplitude'], strict=False))
    for fk in run.modes:
        if fk <= fmax:
            ax2.axhline(fk, color='c', ls='--', lw=0.9)
    ax2.set(xlabel='t [s]', ylabel='f_dom [Hz]', ylim=(0, fmax))
    ax2.legend(fontsize=8, loc='upper right')
    ax2.grid(alpha=0.3)
    png = _save(fig, out, 'spectrogram', ['t_s', 'dominant_frequency_Hz', 'dominant_amplitude_Pa'], rows)
    # the PSD matrix itself (long format would be huge): times x bins <= 1500 Hz
    np.savetxt(
        out / 'spectrogram_psd.csv',
        np.column_stack([times, psd[:, keep]]),
        delimiter=',',
        header='t_s,' + ','.join(f'{f:.2f}Hz' for f in freqs[keep]),
        comments='',
        fmt='%.6g',
    )
    modes = ', '.join(f'{f:.0f}' for f in run.modes) or 'none (motor unknown)'
    return [
        Figure(
            'spectrogram',
            'Spectrogram and dominant frequency',
            f'Chamber-pressure PSD ({src}); dashed: predicted axial modes f_k = k a / (2 L) = {modes} Hz. '
            'Below: dominant frequency of each analysis frame. CSV: dominant frequency; '
            'spectrogram_psd.csv: the PSD matrix.',
            png,
        )
    ]


def fig_timeline(run: RunData, out: Path) -> list[Figure]:
    """Level and amplitude ratio versus time, with thresholds and zones."""
    import matplotlib.pyplot as plt

    st = run.status
    fig, (ax, ax2) = plt.subplots(
        2, 1, figsize=(10, 4.8), sharex=True, layout='constrained', gridspec_kw={'height_ratios': [1, 2]}
    )
    ax.step(st['time'], st['level'], where='mid', color='k')
    ax.set(
        yticks=[0, 1, 2], yticklabels=LEVEL_NAMES, ylim=(-0.3, 2.3), title=f'{run.name}: instability timeline'
    )
    _shade(ax, run.events)
    # Ignition and tail-off frames (detection disarmed) have huge ratios and DC shifts: grey, and
    # left out of the y range so that the quasi-steady part and the thresholds stay readable.
    armed = st['armed'].astype(bool)
    ratio = 100 * st['amplitude_ratio']
    dc = 100 * st['dc_shift_relative']
    ax2.plot(st['time'], ratio, lw=0.8, color='#bbb', label='not armed (ignition / tail-off)')
    ax2.plot(st['time'], np.where(armed, ratio, np.nan), lw=1.1, label='p2p / p_mean (20-1500 Hz)')
    lo, hi = run.thresholds
    ax2.axhline(100 * lo, color=_LEVEL_COLOURS[1], ls='--', label=f'PERTURBED {100 * lo:g} %')
    ax2.axhline(100 * hi, color=_LEVEL_COLOURS[2], ls='--', label=f'UNSTABLE {100 * hi:g} %')
    shown = [ratio[armed], [100 * hi]]
    if np.isfinite(dc).any():
        ax2.plot(st['time'], np.where(armed, dc, np.nan), lw=1.0, color='#5cb85c', label='DC shift [%]')
        shown.append(dc[armed])
    vals = np.concatenate([np.asarray(v, dtype=float) for v in shown])
    vals = vals[np.isfinite(vals)]
    top, bottom = float(vals.max()), min(0.0, float(vals.min()))
    pad = 0.1 * (top - bottom)
    ax2.set_ylim(bottom - pad, top + pad)
    _shade(ax2, run.events)
    ax2.set(xlabel='t [s]', ylabel='[%]')
    ax2.legend(fontsize=8, loc='upper right')
    ax2.grid(alpha=0.3)
    png = _save(
        fig, out, 'timeline', list(_STATUS_FIELDS), zip(*(st[k] for k in _STATUS_FIELDS), strict=False)
    )
    with (out / 'events.csv').open('w', newline='') as f:
        w = csv.writer(f)
        w.writerow(_EVENT_FIELDS)
        w.writerows([e[k] for k in _EVENT_FIELDS] for e in run.events)
    return [
        Figure(
            'timeline',
            'Instability timeline',
            'Level per analysis frame and the amplitude ratio against the thresholds (hysteresis and '
            'minimum duration apply); events.csv: the event table.',
            png,
        )
    ]


def fig_l_star(run: RunData, out: Path) -> str:
    """L* = V_free / A_t over the burn (srm_stand.ballistics) with the paper's remark."""
    import matplotlib.pyplot as plt

    from srm_analysis.modes import L_STAR_PAPER_LIMIT, l_star_history

    f = run.firing
    if f is None or not f.motor or not math.isfinite(f.grain_temperature):
        raise ReportError('no motor or grain temperature (/stand/firing): L* not computed')
    ls = l_star_history(f.motor, f.propellant or None, grain_temperature=float(f.grain_temperature))
    fig, ax = plt.subplots(figsize=(10, 3.4), layout='constrained')
    ax.plot(ls['t'], ls['l_star'], color='#4a6fa5', label='L* = V_free / A_t (0-D ballistics)')
    ax.axhline(L_STAR_PAPER_LIMIT, color='#d9534f', ls='--', label='paper: L* < 150 (in) = 3.81 m')
    for e in run.events:
        if e.get('start') is not None and e.get('end') is not None:
            ax.axvspan(
                e['start'], e['end'], color=_LEVEL_COLOURS.get(int(e['level']), '#f2c744'), alpha=0.25, lw=0
            )
    ax.set(
        xlabel='t [s] (after igniter start; zones shaded in record time)',
        ylabel='L* [m]',
        title=f'{run.name}: chamber characteristic length',
    )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    png = _save(fig, out, 'l_star', ['t_s', 'l_star_m'], zip(ls['t'], ls['l_star'], strict=False))
    remark = (
        f'L* grows from {ls["initial"]:.2f} m at ignition to {ls["final"]:.2f} m at burnout as the grain '
        'burns back. Paper (Conclusions): "smaller ratios between the free initial volume of burning '
        'chamber and the nozzle critic area (L* < 150), coupled with the very low grain initial '
        'temperatures (for example 233 K) can be very favourable for the appearance of a violent '
        'combustion instability zone". The 150 is read in inches (3.81 m): in metres every motor would '
        'qualify, in centimetres (1.5 m) the SPRM-01 itself would not, yet the paper attributes its '
        'violent 233 K firing (Fig. 5) to it. '
        f'This run: {ls["remark"]} (T_i {f.grain_temperature:g} K).'
    )
    return _img(Figure('l_star', 'Chamber characteristic length L*', remark, png))


def _operating_point(run: RunData) -> tuple[str, float, float, float, float] | None:
    """(propellant, T_i K, p_mean Pa, f_dom Hz, amplitude ratio) of the quasi-steady burn."""
    f = run.firing
    if f is None or not f.propellant or not math.isfinite(f.grain_temperature) or not run.status:
        return None
    st = run.status
    armed = st['armed'].astype(bool) & np.isfinite(st['mean_pressure'])
    if not armed.any():
        from srm_analysis.detection import DetectionConfig

        # burning frames only: a run that never burned must not give a response at p_mean ~ 0
        p = np.where(np.isfinite(st['mean_pressure']), st['mean_pressure'], -np.inf)
        armed = (p >= DetectionConfig().min_mean_pressure) & (p > 0.5 * p.max(initial=-np.inf))
    if not armed.any():
        return None
    i = np.flatnonzero(armed)
    k = i[np.nanargmax(st['amplitude_ratio'][i])]
    return (
        f.propellant,
        float(f.grain_temperature),
        float(np.nanmedian(st['mean_pressure'][i])),
        float(st['dominant_frequency'][k]),
        float(st['amplitude_ratio'][k]),
    )


def fig_response(run: RunData, out: Path) -> tuple[list[Figure], str]:
    """Predicted response at the operating point and the curves for the run's T_i (Figs. 18-19)."""
    import matplotlib.pyplot as plt

    from srm_analysis.operating_point import load_propellant_response, response_at

    op_in = _operating_point(run)
    if op_in is None:
        raise ReportError(
            'no operating point: the run has no propellant/grain temperature (/stand/firing) '
            'or no quasi-steady analysis frame'
        )
    prop_name, t_i, p_mean, f_dom, amp = op_in
    prop = load_propellant_response(prop_name)
    freq = np.geomspace(5.0, 5000.0, 400)
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.2), layout='constrained')
    rows = []
    for eps in (0.0, 0.1, 0.3):
        op, res = response_at(prop, p=p_mean, T_i=t_i, freq_hz=freq, p_ratio=eps)
        ax.semilogx(freq, res.R_nl.real / op.n, label=f"p'/p = {eps:g}")
        rows += [
            (eps, f_, om, rl.real, rl.imag, rn.real, rn.imag)
            for f_, om, rl, rn in zip(freq, res.Omega, res.R_lin, res.R_nl, strict=False)
        ]
    p_ratio = amp / 2.0
    op, here = response_at(
        prop, p=p_mean, T_i=t_i, freq_hz=[f_dom] if math.isfinite(f_dom) else [1.0], p_ratio=p_ratio
    )
    if math.isfinite(f_dom):
        ax.plot(
            [f_dom],
            [here.R_nl.real[0] / op.n],
            'o',
            color='k',
            ms=7,
            label=f"operating point: f_dom {f_dom:.0f} Hz, measured p'/p {p_ratio:.3f}",
        )
    for k, fk in enumerate(run.modes[:3], 1):
        ax.axvline(fk, color='c', ls=':', lw=1)
        ax.text(fk, ax.get_ylim()[1], f'f{k}', color='c', fontsize=8, va='top')
    ax.set(
        xlabel='f [Hz]',
        ylabel='Re(R_nl) / n',
        title=f'{prop.name} at T_i = {t_i:.0f} K, p = {p_mean / 1e6:.2f} MPa (Fig. 19 form)',
    )
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, which='both')
    motor = None
    if run.firing is not None and run.firing.motor:
        from srm_analysis.operating_point import load_motor
        from srm_analysis.response_figures import sprm01_pressure

        try:
            motor = load_motor(run.firing.motor)
        except (AnalysisError, OSError, ValueError):
            motor = None
    for tt in sorted({233.0, 313.0, round(t_i, 2)}):
        this = tt == round(t_i, 2)
        # each grain temperature at its own equilibrium pressure (as Fig. 18); this run at its measured one
        p_tt = p_mean if this or motor is None else sprm01_pressure(prop, motor, T_i=tt)
        o2, r2 = response_at(prop, p=p_tt, T_i=tt, freq_hz=freq, p_ratio=0.1)
        ax2.semilogx(
            freq,
            r2.R_nl.real / o2.n,
            lw=2.2 if this else 1.0,
            label=f'T_i = {tt:.0f} K, p = {p_tt / 1e6:.2f} MPa' + (' (this run)' if this else ''),
        )
    ax2.set(xlabel='f [Hz]', ylabel='Re(R_nl) / n', title="grain temperature, p'/p = 0.1 (Fig. 18 form)")
    ax2.legend(fontsize=7)
    ax2.grid(alpha=0.3, which='both')
    png = _save(
        fig, out, 'response', ['p_ratio', 'f_Hz', 'Omega', 'R_lin_re', 'R_lin_im', 'R_nl_re', 'R_nl_im'], rows
    )
    table = (
        f'<table><tr><th>propellant</th><td>{html.escape(prop.name)}</td><th>T_i</th><td>{t_i:.2f} K</td>'
        f'<th>p_mean</th><td>{p_mean / 1e6:.3f} MPa</td></tr>'
        f'<tr><th>r_b</th><td>{op.r_b * 1e3:.2f} mm/s</td><th>T_s</th><td>{op.T_s:.0f} K</td>'
        f'<th>A, H, E</th><td>{op.A:.2f}, {op.H:.3f}, {op.E:.1f}</td></tr>'
        f'<tr><th>f_dom</th><td>{f_dom:.1f} Hz</td><th>Omega</th><td>{here.Omega[0]:.3g}</td>'
        f"<th>R_lin, R_nl (p'/p {p_ratio:.3f})</th><td>{complex(here.R_lin[0]):.3f}, "
        f'{complex(here.R_nl[0]):.3f}</td></tr></table>'
    )
    note = (
        'operating point: median smoothed mean pressure of the armed frames, dominant frequency and '
        "amplitude at the frame of largest p2p/p_mean; model p'/p = amplitude ratio / 2. Response data of "
        f'{prop.name} are illustrative (see docs/response.md).'
    )
    if run.response:
        note += f' The run also holds {len(run.response["t"])} live /analysis/response predictions.'
    return [Figure('response', 'Predicted QSHOD response', note, png)], table


def fig_flight(run: RunData, out: Path) -> list[Figure]:
    """v, x, y and alpha, omega, phi, theta versus t; range against the nominal (Figs. 23-26)."""
    import matplotlib.pyplot as plt

    fl = run.flight
    nom = run.flight_summary.get('nominal_traj')
    if run.flight_source == 'recorded':
        src = 'recorded /flight/state'
    elif run.thrust_sensor() is not None:
        src = 'computed offline from the thrust'
    else:
        src = 'computed offline from a thrust derived from the chamber pressure'
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), layout='constrained')
    for ax, k, unit in zip(axes, ('v', 'x', 'y'), ('m/s', 'm', 'm'), strict=False):
        ax.plot(fl['t'], fl[k], label='this run')
        if nom is not None:
            ax.plot(nom['t'], nom[k], '--', label='nominal')
        ax.set(xlabel='t [s]', ylabel=f'{k} [{unit}]')
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f'{run.name}: trajectory ({src})')
    cols = [k for k in _FLIGHT_FIELDS if k in fl]
    figs = [
        Figure(
            'trajectory',
            'Trajectory: v, x, y versus t',
            f'Paper Figs. 23-24 ({src}).',
            _save(fig, out, 'trajectory', cols, zip(*(fl[k] for k in cols), strict=False)),
        )
    ]
    fig, axes = plt.subplots(1, 4, figsize=(13, 3.4), layout='constrained')
    for ax, k, unit in zip(
        axes, ('alpha', 'omega', 'phi', 'theta'), ('deg', 'deg/s', 'deg', 'deg'), strict=False
    ):
        ax.plot(fl['t'], np.degrees(fl[k]))
        ax.set(xlabel='t [s]', ylabel=f'{k} [{unit}]')
        ax.grid(alpha=0.3)
    fig.suptitle('incidence, pitch rate, pitch and flight-path angles')
    figs.append(
        Figure(
            'attitude',
            'Attitude: alpha, omega, phi, theta versus t',
            'Paper Fig. 25.',
            _save(
                fig,
                out,
                'attitude',
                ['t_s', 'alpha_rad', 'omega_rad_s', 'phi_rad', 'theta_rad'],
                zip(fl['t'], fl['alpha'], fl['omega'], fl['phi'], fl['theta'], strict=False),
            ),
        )
    )
    s = run.flight_summary
    this_range = s.get('range_m', s.get('range', math.nan))
    ref_range = math.nan
    if 'nominal' in s:
        ref_range = s['nominal'].get('range_m', math.nan)
    elif s.get('has_reference'):
        ref_range = this_range - s.get('d_range', math.nan)
    if math.isfinite(ref_range):
        fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 3.6), layout='constrained')
        ax.bar(['nominal', 'this run'], [ref_range, this_range], color=['#999', '#4a6fa5'])
        ax.set(
            ylabel='range X [m]',
            title=f'range: {this_range - ref_range:+.0f} m '
            f'({100 * (this_range - ref_range) / ref_range:+.1f} %)',
        )
        ax2.plot(fl['x'], fl['y'], label='this run')
        if nom is not None:
            ax2.plot(nom['x'], nom['y'], '--', label='nominal')
        ax2.set(xlabel='x [m]', ylabel='y [m]', title='trajectory in the pitch plane')
        ax2.legend(fontsize=8)
        ax2.grid(alpha=0.3)
        figs.append(
            Figure(
                'range',
                'Range against the nominal firing',
                'Paper Fig. 26.',
                _save(
                    fig, out, 'range', ['case', 'range_m'], [('nominal', ref_range), ('this_run', this_range)]
                ),
            )
        )
    return figs


# --------------------------------------------------------------------------- page

_CSS = """body{font-family:system-ui,sans-serif;max-width:1200px;margin:1em auto;padding:0 1em;color:#222}
h1{font-size:1.5em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:1.6em}
figure{margin:1em 0}img{max-width:100%;border:1px solid #eee}figcaption{font-size:.9em;color:#555}
table{border-collapse:collapse;font-size:.85em;margin:.6em 0}td,th{border:1px solid #ccc;padding:2px 6px}
th{background:#f3f3f3;text-align:left}
.note{background:#fff7e0;border-left:4px solid #f2c744;padding:.4em .8em}
.files{font-size:.85em;color:#555}"""


def _img(fig: Figure) -> str:
    b64 = base64.b64encode(fig.png).decode()
    return (
        f'<figure id="fig-{fig.stem}"><img alt="{html.escape(fig.title)}" src="data:image/png;base64,{b64}">'
        f'<figcaption><b>{html.escape(fig.title)}.</b> {html.escape(fig.caption)} '
        f'<span class="files">Files: {fig.stem}.png, {fig.stem}.csv</span></figcaption></figure>'
    )


def _note(text: str) -> str:
    return f'<p class="note">{html.escape(text)}</p>'


#: The page conventions the campaign page shares (srm_analysis.campaign_page).
PAGE_CSS, figure_html, note_html = _CSS, _img, _note


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return '' if not math.isfinite(v) else f'{v:.4g}'
    return html.escape(str(v))


def _event_table(events: Sequence[dict[str, Any]]) -> str:
    if not events:
        return '<p>No instability event: the firing stayed STABLE by the detection thresholds.</p>'
    cols = (
        'event_id',
        'level',
        'start',
        'end',
        'peak_amplitude_ratio',
        'peak_frequency',
        'median_frequency',
        'nearest_mode_frequency',
        'mode_kind',
        'growth_rate',
        'decay_rate',
        'limit_amplitude_ratio',
        'max_dc_shift_relative',
        'close_reason',
    )
    head = ''.join(
        f'<th>{c}</th>'
        for c in (
            '#',
            'level',
            'start [s]',
            'end [s]',
            'peak p2p/p_mean',
            'peak f [Hz]',
            'median f [Hz]',
            'nearest mode [Hz]',
            'what',
            'growth [1/s]',
            'decay [1/s]',
            'limit p2p/p_mean',
            'max DC shift',
            'closed by',
        )
    )
    body = ''
    for e in events:
        cells = []
        for c in cols:
            v = e[c]
            if c == 'level':
                v = LEVEL_NAMES[int(v)]
            elif (
                c in ('peak_amplitude_ratio', 'max_dc_shift_relative', 'limit_amplitude_ratio')
                and isinstance(v, float)
                and math.isfinite(v)
            ):
                v = f'{100 * v:.1f} %'
            cells.append(f'<td>{_fmt(v)}</td>')
        body += '<tr>' + ''.join(cells) + '</tr>'
    return f'<table id="events"><tr>{head}</tr>{body}</table>'


def _flight_table(s: dict[str, Any]) -> str:
    keys = [
        k
        for k in (
            'range_m',
            'range',
            'apogee_m',
            'apogee',
            'burnout_speed_mps',
            'burnout_speed',
            'max_alpha_deg',
            'max_alpha',
            'flight_time_s',
            'flight_time',
            'rail_exit_speed_mps',
            'rail_exit_speed',
            'd_range',
            'statically_stable',
            # srm_flight (issue 13): initial critical period vs pitch period, misalignment flown
            'critical_period_s',
            'critical_period',
            'pitch_period_s',
            'pitch_period',
            'burn_exceeds_critical_period',
            'misalignment_angle_rad',
            'misalignment_angle',
        )
        if k in s
    ]
    rows = ''.join(
        f'<tr><th>{k}</th><td>{_fmt(s[k])}</td>'
        + (f'<td>{_fmt(s["nominal"].get(k, ""))}</td>' if 'nominal' in s else '')
        + '</tr>'
        for k in keys
    )
    head = '<tr><th></th><th>this run</th>' + ('<th>nominal</th>' if 'nominal' in s else '') + '</tr>'
    return f'<table>{head}{rows}</table>'


def make_report(
    run_path: str | Path,
    out_dir: str | Path,
    *,
    elevation: float = 45.0,
    reference: str | Path | None = None,
    offline_flight: bool = True,
    progress: Callable[[str], None] | None = None,
    skip_damaged: bool = False,
    pressure_unit: str = 'Pa',
    plausibility: bool = True,
) -> Path:
    """Write ``out_dir/report.html`` plus the PNG and CSV of every figure; returns the page.

    Parameters
    ----------
    run_path : path
        Recorded run or bag directory.
    out_dir : path
        Output directory (created; existing files of the same names are replaced).
    elevation : float
        Launch elevation, deg, of an offline flight (when the run has no /flight/state).
    reference : path, optional
        Nominal firing bag: its offline flight is the range reference.
    offline_flight : bool
        Compute the trajectory from the thrust when the run has no /flight/state.
    progress : callable, optional
        Called with each section's name as it starts (progress bar).

    Raises
    ------
    ReportError
        The run cannot be read or has no pressure data.
    """
    import matplotlib

    matplotlib.use('Agg')
    step = progress or (lambda _name: None)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    step('read')
    run = load_run(
        run_path, skip_damaged=skip_damaged, pressure_unit=pressure_unit, plausibility=plausibility
    )
    step('analysis')
    try:
        _offline_analysis(run)
    except AnalysisError as exc:
        run.notes.append(f'offline analysis failed: {exc}')
    sections: list[str] = []

    def section(title: str, anchor: str, make: Callable[[], str]) -> None:
        step(anchor)
        try:
            body = make()
        except (ReportError, AnalysisError, ValueError, KeyError, ImportError) as exc:
            body = _note(f'Section not available: {exc}'.splitlines()[0])
        sections.append(f'<section id="{anchor}"><h2>{html.escape(title)}</h2>{body}</section>')

    stats_file = Path(run.path) / 'run_stats.json'  # srm run / srm demo accounting (issue 9)
    live_problems = json.loads(stats_file.read_text()).get('problems', []) if stats_file.is_file() else []
    src_note = {
        'recorded': 'Analysis: live, the recorded /analysis/* topics of the analysis node.'
        + (f' The live run reported: {"; ".join(live_problems)}.' if live_problems else ''),
        'offline': 'Analysis: the run has no /analysis/status topic, so it was computed offline here '
        "with srm_analysis.pipeline.Analyzer (the live node's class, default settings).",
    }.get(run.analysis_source, 'Analysis: not available.')

    def pressure() -> str:
        return _note(src_note) + ''.join(_img(f) for f in fig_pressure(run, out))

    def spectrum() -> str:
        return ''.join(_img(f) for f in fig_spectrogram(run, out))

    def timeline() -> str:
        if not run.status:
            raise ReportError('no analysis frames (record too short or analysis failed)')
        return ''.join(_img(f) for f in fig_timeline(run, out)) + _event_table(run.events)

    def response() -> str:
        figs, table = fig_response(run, out)
        return table + ''.join(_img(f) for f in figs)

    def flight() -> str:
        if not run.flight and not offline_flight:
            raise ReportError('the run has no /flight/state (offline trajectory disabled by --no-flight)')
        _offline_flight(run, elevation=elevation, reference=Path(reference) if reference else None)
        if not run.flight:
            raise ReportError(
                'no /flight/state in the run and no trajectory could be computed'
                + (f' ({run.notes[-1]})' if run.notes else '')
            )
        if run.flight_source == 'recorded':  # live result of the flight node (issue 9)
            fs = run.flight_summary or {}
            why = fs.get('status_reason') or 'no reason given'
            note = _note(
                f'Live result of the flight node, INCOMPLETE ({why}): '
                'the numbers below are those of a shortened flight and must not be trusted.'
                if fs.get('status') == 1 else 'Live result: the recorded /flight/* topics of the flight node.'
            )
        elif run.flight_damage:   # --skip-damaged and damaged thrust data inside the burn
            note = _note(f'Trajectory computed offline, {run.flight_damage}: the numbers below must not '
                         'be taken for a measured flight.')
        elif run.thrust_sensor() is not None:
            note = _note(
                f'The run has no /flight/state: trajectory computed offline from its thrust channel '
                f'{run.thrust_sensor()} with srm_flight (elevation {elevation:g} deg, rocket r127).'
            )
        else:
            motor = run.firing.motor if run.firing is not None and run.firing.motor else 'sprm01 (assumed)'
            note = _note(
                f'The run has no /flight/state and no thrust channel: trajectory computed offline with '
                f'srm_flight from a thrust derived from its chamber pressure (C_F p A_t of motor {motor}; '
                f'elevation {elevation:g} deg, rocket r127).'
            )
        return note + _flight_table(run.flight_summary) + ''.join(_img(f) for f in fig_flight(run, out))

    section('Pressure', 'pressure', pressure)
    section('Spectrum', 'spectrum', spectrum)
    section('Chamber characteristic length L*', 'lstar', lambda: fig_l_star(run, out))
    section('Instability timeline and events', 'timeline', timeline)
    section('Predicted response', 'response', response)
    section('Trajectory', 'flight', flight)
    step('write')
    f = run.firing
    ch = run.channels[run.pressure_sensor()]
    info = (
        f'<table><tr><th>run</th><td>{html.escape(str(run.path))}</td></tr>'
        + (
            f'<tr><th>firing</th><td>{html.escape(f.scenario or "unknown")}: motor '
            f'{html.escape(f.motor or "unknown")}, propellant {html.escape(f.propellant or "unknown")}, T_i '
            + (f'{f.grain_temperature:g} K' if math.isfinite(f.grain_temperature) else 'unknown')
            + '</td></tr>'
            if f
            else '<tr><th>firing</th><td>no /stand/firing message</td></tr>'
        )
        + f'<tr><th>pressure</th><td>{html.escape(ch.sensor_id)}: '
        + f'{ch.duration:.3f} s at {ch.sample_rate:g} Hz'
        + (f', {len(ch.gaps)} gap(s)' if ch.gaps else '')
        + '</td></tr>'
        + f'<tr><th>topics</th><td>{html.escape(", ".join(sorted(run.topics)))}</td></tr></table>'
    )
    notes = ''.join(_note(n) for n in dict.fromkeys(run.notes))
    page = (
        f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>srm report: '
        f'{html.escape(run.name)}</title><style>{_CSS}</style></head><body>'
        f'<h1>Firing report: {html.escape(run.name)}</h1>{info}{notes}{"".join(sections)}'
        f'<p class="files">Made by srm report in {time.perf_counter() - t0:.1f} s.</p></body></html>'
    )
    path = out / 'report.html'
    path.write_text(page)
    return path


# --------------------------------------------------------------------------- command


def _progress_enabled(quiet: bool) -> bool:
    return not quiet and sys.stderr.isatty()


#: Steps make_report announces through its progress callback (read, analysis, 5 sections, write).
_STEPS = 8


def _one(run: str, out: str, opts: dict[str, Any], show: bool, position: int) -> str:
    """One report (in a worker process when parallel); a tqdm bar of its steps if ``show``."""
    bar = None
    started = [0]
    if show:
        from tqdm import tqdm

        bar = tqdm(
            total=_STEPS, desc=Path(run).name, unit='step', position=position, leave=False, file=sys.stderr
        )

    def progress(name: str) -> None:
        if bar is not None:
            if started[0]:
                bar.update(1)  # the previous step is done
            started[0] += 1
            bar.set_postfix_str(name)

    try:
        return str(make_report(run, out, progress=progress, **opts))
    finally:
        if bar is not None:
            bar.close()


def main(argv: Sequence[str] | None = None) -> int:
    """``srm report RUN [RUN ...] [-o DIR] [--quiet] [--jobs N]``; returns the exit status."""
    parser = argparse.ArgumentParser(
        prog='srm report',
        description=(
            'Write a self-contained HTML report (plus the PNG and CSV behind each figure) of recorded runs '
            'or bags. A directory that is not a bag is searched for bags.'
        ),
    )
    parser.add_argument('runs', nargs='+', help='run/bag directories, or directories of runs')
    parser.add_argument(
        '-o',
        '--output',
        type=Path,
        help='output directory (one run: the report itself; '
        'several: one sub-directory per run). Default: <run>_report beside each run',
    )
    parser.add_argument(
        '--elevation',
        type=float,
        default=45.0,
        help='launch elevation of an offline flight, deg (default 45)',
    )
    parser.add_argument('--reference', help='nominal firing bag: range reference of the trajectory section')
    parser.add_argument(
        '--no-flight', action='store_true', help='no offline trajectory when the run has no /flight/state'
    )
    parser.add_argument('-j', '--jobs', type=int, default=0, help='parallel processes (default: all cores)')
    parser.add_argument(
        '-q', '--quiet', action='store_true', help='no progress bars, print only the page paths'
    )
    parser.add_argument(
        '--skip-damaged',
        action='store_true',
        help='report around damaged chunks (shaded, listed) instead of stopping',
    )
    parser.add_argument(
        '--pressure-unit',
        default='Pa',
        help='unit of a numeric (std_msgs) pressure topic: Pa (default), kPa, MPa, bar, psi '
        '(FluidPressure is Pa)',
    )
    parser.add_argument(
        '--no-plausibility',
        action='store_true',
        help='report such a topic even if its peak is implausible for the unit (outside 1 kPa..60 MPa)',
    )
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    if not 0.0 < args.elevation < 90.0:
        parser.exit(2, f'srm report: --elevation must be in (0, 90) deg, got {args.elevation:g}\n')
    try:
        runs = find_runs(args.runs)
    except ReportError as exc:
        print(f'srm report: {exc}', file=sys.stderr)
        return 1
    if args.output is None:
        outs = [r.parent / f'{r.name}_report' for r in runs]
    elif len(runs) == 1:
        outs = [args.output]
    else:
        outs = [args.output / r.name for r in runs]
    show = _progress_enabled(args.quiet)
    jobs = args.jobs or os.cpu_count() or 1
    jobs = max(1, min(jobs, len(runs)))
    opts = {
        'elevation': args.elevation,
        'reference': args.reference,
        'offline_flight': not args.no_flight,
        'skip_damaged': args.skip_damaged,
        'pressure_unit': args.pressure_unit,
        'plausibility': not args.no_plausibility,
    }
    status = 0
    results: dict[int, str] = {}
    if jobs == 1:
        for i, (r, o) in enumerate(zip(runs, outs, strict=False)):
            try:
                results[i] = _one(str(r), str(o), opts, show, 0)
            except ReportError as exc:
                print(f'srm report: {exc}', file=sys.stderr)
                status = 1
            except Exception as exc:  # one bad run must not lose the others' reports
                print(f'srm report: {runs[i]}: {type(exc).__name__}: {exc}'.splitlines()[0], file=sys.stderr)
                status = 1
    else:
        from tqdm import tqdm

        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = {
                pool.submit(_one, str(r), str(o), opts, False, 0): i
                for i, (r, o) in enumerate(zip(runs, outs, strict=False))
            }
            for fut in tqdm(
                as_completed(futures),
                total=len(futures),
                desc='reports',
                unit='run',
                disable=not show,
                file=sys.stderr,
            ):
                i = futures[fut]
                try:
                    results[i] = fut.result()
                except ReportError as exc:
                    print(f'srm report: {exc}', file=sys.stderr)
                    status = 1
                except Exception as exc:  # one bad run must not lose the others' reports
                    print(
                        f'srm report: {runs[i]}: {type(exc).__name__}: {exc}'.splitlines()[0], file=sys.stderr
                    )
                    status = 1
    for i in sorted(results):
        print(results[i])
    return status


if __name__ == '__main__':
    sys.exit(main())
