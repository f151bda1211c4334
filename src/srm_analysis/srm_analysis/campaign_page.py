"""Outputs of ``srm campaign``: the HTML page, the table (CSV, Parquet, JSON) and the figures.

The page follows the run report's conventions (:mod:`srm_analysis.report`): one
self-contained HTML file, figures embedded as base64 PNG and written beside it as PNG plus
the CSV of the plotted numbers, no script, no network. Files in ``OUT``:

* ``index.html``: the page (sensitivity per motor + propellant, figures, the firing table
  with a link to each firing's report, the firings left out and why);
* ``campaign.csv`` / ``campaign.parquet`` (pyarrow) / ``campaign.json``: a row per firing
  (the columns of :func:`srm_analysis.campaign_firing.summarise_firing`; events as text in
  the CSV, as JSON text in Parquet, as a list in JSON);
* ``sensitivity.csv``: a row per motor + propellant fit;
* ``plateau_vs_T``, ``action_time_vs_T``, ``instability_vs_T`` (``.png`` and ``.csv``).
"""

from __future__ import annotations

import csv
import html
import json
import math
import platform
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from srm_analysis.campaign_fit import SensitivityFit, fit_sensitivity
from srm_analysis.cli import jsonable
from srm_analysis.report import PAGE_CSS, Figure, figure_html, note_html, save_figure

__all__ = ['COLUMNS', 'events_text', 'flat_row', 'write_outputs']

#: Leading columns of the table, in order; any other scalar field of a row follows, sorted.
COLUMNS = (
    'name',
    'bag',
    'status',
    'reason',
    'verify',
    'verify_detail',
    'motor',
    'propellant',
    'scenario',
    'grain_temperature',
    'kn',
    'sample_rate',
    'duration',
    'plateau_pressure',
    'plateau_std',
    'plateau_frames',
    'action_time',
    'action_start',
    'action_end',
    'total_impulse',
    'peak_pressure',
    'peak_mean_pressure',
    'verdict',
    'n_events',
    'max_amplitude_ratio',
    'max_amplitude_ratio_frequency',
    'max_dc_shift_relative',
    'worst_event_frequency',
    'worst_event_amplitude_ratio',
    'worst_event_mode',
)
_SKIP = {'events', 'notes', 'report_dir'}
_COLOURS = ('#4a6fa5', '#d9534f', '#5cb85c', '#f0ad4e', '#6f42c1', '#17a2b8', '#6c757d', '#e83e8c')
_MARKERS = {'STABLE': 'o', 'PERTURBED': 's', 'UNSTABLE': '^'}
# the run report's page conventions, a wider page and a few table classes
_CSS = PAGE_CSS.replace('max-width:1200px', 'max-width:1300px') + (
    'td.num{text-align:right}.bad{background:#fdecea}'
)


def events_text(events: Sequence[dict[str, Any]]) -> str:
    """Compact text of a firing's events: ``LEVEL start-end s f Hz k=K p2p % DC %; ...``."""
    parts = []
    for e in events:
        text = f'{e.get("level", "?")} {_num(e.get("start"), ".3f")}-{_num(e.get("end"), ".3f")} s'
        text += f' {_num(e.get("median_frequency"), ".1f")} Hz k={e.get("nearest_mode", 0)}'
        text += f' p2p {_pct(e.get("peak_amplitude_ratio"))}'
        text += f' DC {_pct(e.get("max_dc_shift_relative"), sign=True)}'
        for key in ('kind', 'mode_kind'):
            if e.get(key):
                text += f' {key} {e[key]}'
        if _finite(e.get('growth_rate')):
            text += f' growth {float(e["growth_rate"]):.3g} 1/s'
        parts.append(text)
    return '; '.join(parts)


def flat_row(row: dict[str, Any]) -> dict[str, Any]:
    """The table row: scalars only (events as text, notes joined)."""
    out = {k: row.get(k) for k in COLUMNS}
    extra = sorted(k for k, v in row.items() if k not in out and k not in _SKIP and _scalar(v))
    for k in extra:
        out[k] = row[k]
    out['events'] = events_text(row.get('events', []))
    out['notes'] = '; '.join(row.get('notes', []))
    return out


def _scalar(v: Any) -> bool:
    return v is None or isinstance(v, str | bool | int | float)


def _finite(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _num(v: Any, fmt: str = '.4g') -> str:
    return format(float(v), fmt) if _finite(v) else '-'


def _scaled(v: Any, scale: float, fmt: str) -> str:
    return format(float(v) * scale, fmt) if _finite(v) else '-'


def _pct(v: Any, *, sign: bool = False, digits: int = 1) -> str:
    return format(100 * float(v), f'{"+" if sign else ""}.{digits}f') + ' %' if _finite(v) else '-'


# --------------------------------------------------------------------------- table files


def _write_tables(rows: list[dict[str, Any]], out: Path) -> tuple[list[str], str]:
    """campaign.csv, campaign.parquet (pyarrow); returns (columns, parquet note)."""
    flat = [flat_row(r) for r in rows]
    columns: list[str] = []
    for f in flat:
        columns += [k for k in f if k not in columns]
    with (out / 'campaign.csv').open('w', newline='') as fh:
        w = csv.DictWriter(fh, fieldnames=columns)
        w.writeheader()
        for f in flat:
            w.writerow({k: '' if isinstance(v, float) and not math.isfinite(v) else v for k, v in f.items()})
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return columns, 'pyarrow is not installed: no campaign.parquet (the CSV and JSON hold the same table)'
    data: dict[str, list[Any]] = {k: [] for k in columns}
    for f, r in zip(flat, rows, strict=True):
        for k in columns:
            v = f.get(k)
            if k == 'events':
                v = json.dumps(jsonable(r.get('events', [])))
            data[k].append(v)
    arrays = {}
    for k, values in data.items():
        kinds = {type(v) for v in values if v is not None}
        if kinds <= {int, float} and float in kinds:
            arrays[k] = pa.array([None if v is None else float(v) for v in values], type=pa.float64())
        elif kinds <= {int, float, bool}:
            arrays[k] = pa.array(values)
        else:
            arrays[k] = pa.array([None if v is None else str(v) for v in values], type=pa.string())
    pq.write_table(pa.table(arrays), out / 'campaign.parquet')
    return columns, ''


def _write_sensitivity(fits: list[SensitivityFit], out: Path) -> None:
    keys = [k for k in SensitivityFit.__dataclass_fields__ if k != 'members']
    with (out / 'sensitivity.csv').open('w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(keys)
        for f in fits:
            d = f.as_dict()
            w.writerow([' '.join(f'{v:g}' for v in d[k]) if isinstance(d[k], list) else d[k] for k in keys])


# --------------------------------------------------------------------------- figures


def _save(fig: Any, out: Path, stem: str, header: Sequence[str], rows: Any) -> bytes:
    return save_figure(fig, out, stem, header, rows, dpi=90)


def _groups(rows: list[dict[str, Any]]) -> dict[tuple[str, str], list[dict[str, Any]]]:
    g: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        if r.get('status') == 'ok' and _finite(r.get('grain_temperature')):
            g.setdefault((r.get('motor') or '?', r.get('propellant') or '?'), []).append(r)
    return dict(sorted(g.items()))


def _fig_laws(
    rows: list[dict[str, Any]], fits: list[SensitivityFit], out: Path
) -> list[tuple[str, str, str, bytes]]:
    import matplotlib.pyplot as plt

    groups = _groups(rows)
    by_key = {(f.motor, f.propellant): f for f in fits}
    figs = []
    for stem, key, unit, scale, law, title in (
        ('plateau_vs_T', 'plateau_pressure', 'MPa', 1e-6, 'plateau_law', 'Plateau pressure against T_i'),
        ('action_time_vs_T', 'action_time', 's', 1.0, 'action_law', 'Action time against T_i'),
    ):
        fig, ax = plt.subplots(figsize=(9, 4.4), layout='constrained')
        table = []
        for i, ((motor, prop), rs) in enumerate(groups.items()):
            c = _COLOURS[i % len(_COLOURS)]
            T = np.array([r['grain_temperature'] for r in rs], dtype=float)
            y = np.array([r.get(key, math.nan) for r in rs], dtype=float)
            ax.plot(T, y * scale, 'o', color=c, ms=5, label=f'{motor} / {prop}')
            table += [(motor, prop, r['name'], t, v, '') for r, t, v in zip(rs, T, y, strict=True)]
            f = by_key.get((motor, prop))
            if f is not None and _finite(f.pi_K) and (key != 'action_time' or _finite(f.action_slope)):
                tt = np.linspace(min(f.temperatures), max(f.temperatures), 60)
                yy = getattr(f, law)(tt)
                if key == 'plateau_pressure':
                    lab = f'fit: pi_K = {1e3 * f.pi_K:.3f} e-3/K'
                else:
                    lab = f'fit: d ln t_a/dT = {1e3 * f.action_slope:.3f} e-3/K'
                ax.plot(tt, yy * scale, '-', color=c, lw=1.2, label=lab)
                table += [(motor, prop, 'fit', t, v, 'law') for t, v in zip(tt, yy, strict=True)]
        ax.set(xlabel='T_i [K]', ylabel=f'{key.replace("_", " ")} [{unit}]', title=title)
        ax.grid(alpha=0.3)
        if groups:
            ax.legend(fontsize=8)
        caption = (
            'Each point a firing (kernel-smoothed mean over the steady part); lines: the fitted law '
            'p = p_ref exp(pi_K (T_i - T_ref)) at constant Kn.'
            if key == 'plateau_pressure'
            else 'Action time (10 % of the peak smoothed pressure); lines: the fitted ln t_a = c + s T_i '
            '(expected s = -pi_K: t_a ~ web / r_b).'
        )
        figs.append(
            (stem, title, caption,
             _save(fig, out, stem, ['motor', 'propellant', 'firing', 'T_i_K', key, 'kind'], table))
        )
    return figs


def _fig_instability(rows: list[dict[str, Any]], out: Path) -> tuple[str, str, str, bytes]:
    import matplotlib.pyplot as plt

    groups = _groups(rows)
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4.4), layout='constrained')
    table = []
    for i, ((motor, prop), rs) in enumerate(groups.items()):
        c = _COLOURS[i % len(_COLOURS)]
        for verdict, marker in _MARKERS.items():
            sel = [r for r in rs if r.get('verdict') == verdict]
            if not sel:
                continue
            T = [r['grain_temperature'] for r in sel]
            amp = [100 * float(r.get('max_amplitude_ratio', math.nan)) for r in sel]
            ax.plot(T, amp, marker, color=c, ms=6, mfc='none' if verdict == 'STABLE' else c,
                    label=f'{motor} / {prop} {verdict}')
            if verdict != 'STABLE':
                f = [float(r.get('worst_event_frequency', math.nan)) for r in sel]
                ax2.plot(T, f, marker, color=c, ms=6, label=f'{motor} / {prop} {verdict}')
        for r in rs:
            table.append((motor, prop, r['name'], r['grain_temperature'], r.get('verdict'),
                          r.get('max_amplitude_ratio'), r.get('worst_event_frequency'),
                          r.get('max_dc_shift_relative')))
    ax.set(xlabel='T_i [K]', ylabel='max p2p / p_mean [%]', title='instability amplitude', yscale='log')
    ax2.set(xlabel='T_i [K]', ylabel='f [Hz]', title='frequency of the worst event (firings with events)')
    for a in (ax, ax2):
        a.grid(alpha=0.3, which='both')
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=7)
    png = _save(fig, out, 'instability_vs_T',
                ['motor', 'propellant', 'firing', 'T_i_K', 'verdict', 'max_amplitude_ratio',
                 'worst_event_frequency_Hz', 'max_dc_shift_relative'], table)
    return ('instability_vs_T', 'Instability amplitude and frequency against T_i',
            'Largest amplitude ratio of the quasi-steady frames (hollow: STABLE firings) and the median '
            'frequency of each firing\'s worst event. The paper: violent low-frequency oscillation at 233 K, '
            'small high-frequency ones at 313 K.', png)


# --------------------------------------------------------------------------- page


def _img(stem: str, title: str, caption: str, png: bytes) -> str:
    return figure_html(Figure(stem, title, caption, png))


_note = note_html


def _ci(v: float, ci: float, scale: float = 1e3, fmt: str = '.4f') -> str:
    if not _finite(v):
        return '-'
    s = format(v * scale, fmt)
    return s + (f' ± {format(ci * scale, fmt)}' if _finite(ci) else ' (no interval)')


def _sensitivity_table(fits: list[SensitivityFit]) -> str:
    if not fits:
        return '<p>No group of usable firings with a known motor, propellant and grain temperature.</p>'
    head = (
        '<tr><th>motor</th><th>propellant</th><th>firings</th><th>T_i [K]</th><th>Kn</th>'
        '<th>pi_K [1e-3/K]</th><th>n</th><th>sigma_p [1e-3/K]</th><th>sigma_p textbook (1-n) pi_K</th>'
        '<th>file sigma_p</th><th>paper sigma_p</th><th>vs file</th><th>vs paper</th>'
        '<th>d ln t_a/dT [1e-3/K]</th><th>scatter of ln p</th><th>notes</th></tr>'
    )
    body = ''
    for f in fits:
        temps = f.temperatures
        t_txt = f'{len(temps)}: {min(temps):g}-{max(temps):g}' if temps else '-'
        n_txt = (f'{f.n:.4f}' + (f' ± {f.n_ci:.4f}' if _finite(f.n_ci) else '') + f' ({f.n_source})'
                 if _finite(f.n) else '-')
        body += (
            f'<tr><td>{html.escape(f.motor)}</td><td>{html.escape(f.propellant)}</td>'
            f'<td class="num">{f.firings}</td><td>{t_txt}</td>'
            f'<td>{", ".join(f"{k:g}" for k in f.kn_values) or "-"}</td>'
            f'<td>{_ci(f.pi_K, f.pi_K_ci)}</td><td>{n_txt}</td>'
            f'<td><b>{_ci(f.sigma_p, f.sigma_p_ci)}</b></td>'
            f'<td>{_ci(f.sigma_p_textbook, f.sigma_p_textbook_ci)}</td>'
            f'<td>{_num(1e3 * f.sigma_p_file if _finite(f.sigma_p_file) else None, ".3f")}</td>'
            f'<td>{_num(1e3 * f.sigma_p_paper if _finite(f.sigma_p_paper) else None, ".3f")}</td>'
            f'<td>{_pct(f.deviation_file, sign=True, digits=2)}</td>'
            f'<td>{_pct(f.deviation_paper, sign=True, digits=2)}</td>'
            f'<td>{_ci(f.action_slope, f.action_slope_ci, fmt=".3f")}</td>'
            f'<td>{_pct(f.residual_rms, digits=3)}</td><td>{html.escape(f.message)}</td></tr>'
        )
    return f'<table id="sensitivity">{head}{body}</table>'


def _firing_table(rows: list[dict[str, Any]]) -> str:
    elevs = sorted({k for r in rows for k in r if k.startswith('range_') and k.endswith('deg')},
                   key=lambda k: -float(k[6:-3]))
    head = ('<tr><th>firing</th><th>motor</th><th>propellant</th><th>T_i [K]</th><th>verify</th>'
            '<th>plateau [MPa]</th><th>action time [s]</th><th>impulse [kN s]</th><th>peak [MPa]</th>'
            '<th>verdict</th><th>max p2p/p</th><th>events</th>'
            + ''.join(f'<th>range {k[6:-3]}° [km]</th>' for k in elevs) + '</tr>')
    body = ''
    for r in rows:
        ok = r.get('status') == 'ok'
        name = html.escape(r['name'])
        link = f'<a href="{html.escape(r["report"])}">{name}</a>' if r.get('report') else name
        cells = [
            link, html.escape(r.get('motor') or '-'), html.escape(r.get('propellant') or '-'),
            _num(r.get('grain_temperature'), 'g'),
            html.escape(r.get('verify') or '-') if ok else html.escape(r.get('status', '')),
            _scaled(r.get('plateau_pressure'), 1e-6, '.3f'),
            _num(r.get('action_time'), '.3f'),
            _scaled(r.get('total_impulse'), 1e-3, '.2f'),
            _scaled(r.get('peak_pressure'), 1e-6, '.3f'),
            html.escape(r.get('verdict', '-') if ok else '-'),
            _pct(r.get('max_amplitude_ratio')),
            html.escape(events_text(r.get('events', [])) or ('-' if ok else r.get('reason', ''))),
            *(_scaled(r.get(k), 1e-3, '.3f') for k in elevs),
        ]
        cls = '' if ok and r.get('verify') in ('ok', 'partial', '') else ' class="bad"'
        body += f'<tr{cls}>' + ''.join(f'<td>{c}</td>' for c in cells) + '</tr>'
    return f'<table id="firings">{head}{body}</table>'


def write_outputs(
    rows: list[dict[str, Any]],
    out: Path,
    *,
    inputs: Sequence[str] = (),
    timing: dict[str, Any] | None = None,
) -> Path:
    """Write every campaign output into ``out``; returns the page path."""
    import matplotlib

    matplotlib.use('Agg')
    out.mkdir(parents=True, exist_ok=True)
    fits, excluded = fit_sensitivity(rows)
    columns, parquet_note = _write_tables(rows, out)
    _write_sensitivity(fits, out)
    (out / 'campaign.json').write_text(
        json.dumps(
            jsonable({
                'inputs': list(inputs),
                'timing': timing or {},
                'firings': rows,
                'sensitivity': [f.as_dict() for f in fits],
                'excluded': [{'name': n, 'reason': w} for n, w in excluded],
            }),
            indent=1,
        )
        + '\n'
    )
    figs = [*_fig_laws(rows, fits, out), _fig_instability(rows, out)]
    n_ok = sum(r.get('status') == 'ok' for r in rows)
    t = timing or {}
    info = (
        f'<table><tr><th>inputs</th><td>{html.escape(", ".join(inputs))}</td></tr>'
        f'<tr><th>firings</th><td>{len(rows)} found, {n_ok} analysed, {len(excluded)} left out of the fits'
        f'</td></tr>'
        + (f'<tr><th>run</th><td>summary {t.get("summary_s", math.nan):.1f} s, total '
           f'{t.get("total_s", math.nan):.1f} s on {html.escape(str(t.get("where", "")))} '
           f'(Python {platform.python_version()})</td></tr>' if t else '')
        + '<tr><th>files</th><td>campaign.csv, '
        + ('' if parquet_note else 'campaign.parquet, ')
        + 'campaign.json, sensitivity.csv</td></tr></table>'
    )
    notes = _note(parquet_note) if parquet_note else ''
    excl = (
        '<table id="excluded"><tr><th>firing</th><th>why</th></tr>'
        + ''.join(f'<tr><td>{html.escape(n)}</td><td>{html.escape(w)}</td></tr>' for n, w in excluded)
        + '</table>'
        if excluded
        else '<p>None: every firing entered its group\'s fit.</p>'
    )
    method = (
        'Plateau pressure: mean of the kernel-smoothed mean over the steady part (armed, quasi-steady '
        'frames 0.15 s or more from any instability event). pi_K = d ln p / d T_i at constant Kn '
        '(least squares; ln Kn as a second regressor when a group spans several Kn). sigma_p from the '
        'quasi-steady balance with the gas-density term, (1-n) ln p - ln(1 - p/(rho_p (RT)_eff)) = '
        'const + ln Kn + sigma_p T_i; the textbook (1-n) pi_K is given beside it. Intervals: 95 %, '
        'Student t. Groups: motor + propellant, never fitted together.'
    )
    page = (
        '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>srm campaign</title>'
        f'<style>{_CSS}</style></head><body><h1>Test campaign: {len(rows)} firing(s)</h1>{info}{notes}'
        f'<section id="sensitivity-section"><h2>Temperature sensitivity</h2>{_note(method)}'
        f'{_sensitivity_table(fits)}</section>'
        '<section id="figures"><h2>Against the grain temperature</h2>'
        + ''.join(_img(*f) for f in figs)
        + f'</section><section id="firings-section"><h2>Firings</h2>{_firing_table(rows)}</section>'
        f'<section id="excluded-section"><h2>Left out of the fits</h2>{excl}</section>'
        f'<p class="files">Columns of campaign.csv: {html.escape(", ".join(columns))}.</p></body></html>'
    )
    path = out / 'index.html'
    path.write_text(page)
    return path
