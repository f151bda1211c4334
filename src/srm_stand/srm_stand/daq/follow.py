"""Following a file while the DAQ writes it: CSV/TSV being appended, TDMS written segment by segment.

A follower is a source like the network receivers: it polls the file every
``poll_period`` seconds and puts a HELLO (channels from the header) then DATA frames (the
new rows or samples) on the ingest queue, so the same assembler, publishing and trigger
path runs. Units and columns follow ``srm import`` (:mod:`srm_stand.importers`): a header
``p_head [MPa]``, a time column ``t``/``time`` (``[ms]`` too) giving the rate from its
first rows, or ``sample_rate``; ``thrust``/``force`` columns are force.

* CSV/TSV: only complete lines (ending in a newline) are read; a line that is not numbers
  gives one error naming file and line and NaN samples (the index goes on: a flagged
  sample, not a silent gap). A file that shrinks (rewritten) starts a new session.
* TDMS: the file is re-read when it grows (nptdms reads whole files; a half-written last
  segment is retried at the next poll); the samples beyond those already sent are sent.
  Channels with a pressure or force ``unit_string`` are followed, rate from ``wf_increment``.

No rclpy here.
"""

from __future__ import annotations

import contextlib
import csv
import os
import threading
from pathlib import Path

import numpy as np

from srm_stand.daq.protocol import ChannelSpec, Data, Hello, Section
from srm_stand.daq.receiver import IngestQueue
from srm_stand.daq.session import Notice
from srm_stand.errors import DaqError, DaqImportError
from srm_stand.importers.common import (
    FORCE_UNITS,
    PRESSURE_UNITS,
    canonical_unit,
    force_factor,
    pressure_factor,
    split_header_unit,
)

__all__ = ['CsvFollower', 'TdmsFollower']

_TIME_NAMES = ('t', 'time', 'time_s', 'timestamp', 'zeit')
_TIME_UNITS = {'s': 1.0, 'ms': 1e-3, 'us': 1e-6}
_THRUST_NAMES = ('thrust', 'force', 'f', 'load', 'load_cell')


class _Follower:
    def __init__(
        self,
        path: Path,
        queue: IngestQueue,
        *,
        poll_period: float = 0.05,
        sample_rate: float | None = None,
        unit: str | None = None,
    ) -> None:
        self.path = Path(path)
        if not self.path.parent.is_dir():
            raise DaqError(f'--source: {self.path.parent} is not a directory')
        self.queue = queue
        self.poll_period = float(poll_period)
        self.sample_rate = sample_rate
        self.unit = unit
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run_safe, name='daq-follow', daemon=True)
        self.session_id = int.from_bytes(os.urandom(4), 'little')
        self.sequence = 0
        self.channels: tuple[ChannelSpec, ...] | None = None
        self.sent = 0
        self.errors = 0
        self.refused = 0

    @property
    def url(self) -> str:
        return f'file:{self.path}'

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        if self._stop.is_set():
            with contextlib.suppress(DaqError, OSError):
                self._poll()  # what was written just before the stop

    def notice(self, level: str, text: str) -> None:
        if level == 'error':
            self.errors += 1
        self.queue.put('notice', Notice(level, text), 0)

    def _hello(self, channels: tuple[ChannelSpec, ...]) -> None:
        self.channels = channels
        self.queue.put(
            'hello',
            (
                Hello(
                    self.session_id,
                    self.sequence,
                    channels,
                    stream=str(self.path),
                    description=f'following {self.path.name}',
                ),
                self.url,
            ),
            64,
        )
        self.sequence += 1

    def _data(self, sections: list[Section]) -> None:
        if not sections:
            return
        frame = Data(self.session_id, self.sequence, tuple(sections))
        self.sequence += 1
        self.queue.put('data', frame, sum(s.raw.nbytes for s in sections) + 64, stop=self._stop)

    def _restart(self, why: str) -> None:
        self.notice('warn', f'{self.path}: {why}; a new session starts')
        self.session_id = (self.session_id + 1) & 0xFFFFFFFF
        self.sequence = 0
        self.channels = None

    def _run_safe(self) -> None:
        while not self._stop.is_set():
            try:
                self._poll()
            except DaqError as exc:
                self.notice('error', str(exc))
                self._stop.wait(1.0)
            self._stop.wait(self.poll_period)

    def _poll(self) -> None:
        raise NotImplementedError


class CsvFollower(_Follower):
    """A CSV/TSV file being appended (see the module docstring)."""

    def __init__(self, path: Path, queue: IngestQueue, **kw: object) -> None:
        super().__init__(path, queue, **kw)  # type: ignore[arg-type]
        self._pos = 0
        self._line = 0
        self._partial = b''
        self._header: list[str] | None = None
        self._delim = ','
        self._pending: list[tuple[int, list[str]]] = []
        self._cols: list[tuple[int, ChannelSpec]] = []
        self._t_idx: int | None = None
        self._index = 0

    def _poll(self) -> None:
        try:
            size = self.path.stat().st_size
        except FileNotFoundError:
            return
        if size < self._pos:
            self._restart(f'file shrank from {self._pos} to {size} bytes (rewritten)')
            self._pos, self._line, self._partial, self._header, self._pending, self._index = (
                0,
                0,
                b'',
                None,
                [],
                0,
            )
        if size == self._pos:
            return
        with self.path.open('rb') as f:
            f.seek(self._pos)
            chunk = f.read(size - self._pos)
        self._pos += len(chunk)
        data = self._partial + chunk
        cut = data.rfind(b'\n')
        if cut < 0:
            self._partial = data
            return
        self._partial = data[cut + 1 :]
        text = data[: cut + 1].decode('utf-8-sig', errors='replace')
        rows = []
        for line in text.splitlines():
            self._line += 1
            if not line.strip():
                continue
            if self._header is None:
                if line.lstrip().startswith('#'):
                    continue
                self._start_header(line)
                continue
            rows.append((self._line, line))
        if rows:
            self._rows(rows)

    def _start_header(self, line: str) -> None:
        self._delim = (
            '\t'
            if self.path.suffix.lower() == '.tsv' or '\t' in line
            else (';' if ';' in line and ',' not in line else ',')
        )
        self._header = [h.strip() for h in next(csv.reader([line], delimiter=self._delim))]

    def _channels(self) -> None:
        """Columns and rate, once the header and enough rows to know the rate are there."""
        assert self._header is not None
        names_units = [split_header_unit(h) for h in self._header]
        where = f'{self.path}: line {self._pending[0][0] if self._pending else self._line}'
        t_idx = next((k for k, (n, _) in enumerate(names_units) if n.lower() in _TIME_NAMES), None)
        rate = self.sample_rate
        if t_idx is not None and not rate:
            t_unit = names_units[t_idx][1] or 's'
            if t_unit not in _TIME_UNITS:
                raise DaqError(f'{self.path}: time column {self._header[t_idx]!r}: unknown unit {t_unit!r}')
            try:
                t = np.array([float(r[t_idx]) for _, r in self._pending[:8]]) * _TIME_UNITS[t_unit]
            except (ValueError, IndexError):
                raise DaqError(f'{where}: time column is not a number') from None
            dt = np.diff(t)
            if dt.size == 0 or not np.all(dt > 0) or np.ptp(dt) > 0.05 * dt.mean():
                raise DaqError(f'{where}: time column is not uniformly increasing')
            rate = 1.0 / float(dt.mean())
        if not rate:
            raise DaqError(f'{self.path}: no time column (t, time, ...) and no sample_rate given')
        cols = []
        for k, (name, unit) in enumerate(names_units):
            if k == t_idx:
                continue
            if name.lower() in _THRUST_NAMES:
                u = unit or 'N'
                try:
                    factor = force_factor(u, f'{self.path}: column {self._header[k]!r}')
                except DaqImportError as exc:
                    raise DaqError(str(exc)) from None
                cols.append((k, ChannelSpec('thrust', 'force', 'N', rate, scale=factor)))
                continue
            u = unit or self.unit
            if u is None or canonical_unit(u) not in PRESSURE_UNITS:
                continue
            cols.append(
                (
                    k,
                    ChannelSpec(
                        name,
                        'pressure',
                        'Pa',
                        rate,
                        scale=pressure_factor(u, f'{self.path}: column {self._header[k]!r}'),
                    ),
                )
            )
        if not cols:
            raise DaqError(f'{self.path}: no pressure column (no header like "p_head [MPa]"; give the unit)')
        self._cols, self._t_idx = cols, t_idx
        self._hello(tuple(c for _, c in cols))

    def _rows(self, rows: list[tuple[int, str]]) -> None:
        parsed = list(
            zip((ln for ln, _ in rows), csv.reader((r for _, r in rows), delimiter=self._delim), strict=True)
        )
        if self.channels is None:
            self._pending.extend(parsed)
            if len(self._pending) < 3 and not self.sample_rate:
                return
            self._channels()
            parsed, self._pending = self._pending, []
        width = len(self._header or [])
        values = np.full((len(parsed), len(self._cols)), np.nan)
        for i, (ln, cells) in enumerate(parsed):
            if len(cells) != width:
                self.notice(
                    'error',
                    f'{self.path}: line {ln}: {len(cells)} fields, the header has {width}; '
                    'samples flagged invalid (NaN)',
                )
                continue
            for j, (k, _) in enumerate(self._cols):
                cell = cells[k].strip()
                try:
                    values[i, j] = float(cell) if cell else np.nan
                except ValueError:
                    self.notice(
                        'error',
                        f'{self.path}: line {ln}: column {self._header[k]!r}: not a number: '
                        f'{cell!r}; sample flagged invalid (NaN)',
                    )
        self._data([Section(j, self._index, values[:, j]) for j in range(len(self._cols))])
        self._index += len(parsed)
        self.sent += len(parsed)


class TdmsFollower(_Follower):
    """A TDMS file written segment by segment (see the module docstring)."""

    def __init__(self, path: Path, queue: IngestQueue, **kw: object) -> None:
        super().__init__(path, queue, **kw)  # type: ignore[arg-type]
        self._size = 0
        self._keys: list[str] = []
        self._sent: list[int] = []
        self._retries = 0

    def _poll(self) -> None:
        from nptdms import TdmsFile

        try:
            size = self.path.stat().st_size
        except FileNotFoundError:
            return
        if size == self._size:
            return
        if size < self._size:
            self._restart(f'file shrank from {self._size} to {size} bytes (rewritten)')
            self._keys, self._sent = [], []
        try:
            tdms = TdmsFile.read(self.path)
        except Exception as exc:
            self._retries += 1
            if self._retries % 100 == 1 and self._retries > 1:
                self.notice(
                    'warn',
                    f'{self.path}: still unreadable after {self._retries} polls '
                    f'({type(exc).__name__}: {exc})',
                )
            return
        self._size = size
        chans = {f'{g.name}/{c.name}': c for g in tdms.groups() for c in g.channels()}
        if self.channels is None:
            specs, keys = [], []
            for key, ch in chans.items():
                unit = canonical_unit(str(ch.properties.get('unit_string', '') or ''))
                inc = ch.properties.get('wf_increment')
                rate = 1.0 / float(inc) if inc else self.sample_rate
                if not rate or not (unit in PRESSURE_UNITS or unit in FORCE_UNITS):
                    continue
                if unit in PRESSURE_UNITS:
                    specs.append(
                        ChannelSpec(key.split('/', 1)[1], 'pressure', 'Pa', rate, scale=PRESSURE_UNITS[unit])
                    )
                else:
                    specs.append(ChannelSpec('thrust', 'force', 'N', rate, scale=FORCE_UNITS[unit]))
                keys.append(key)
            if not specs:
                return  # no channel with a unit yet (the first segment may hold only properties)
            self._keys, self._sent = keys, [0] * len(keys)
            self._hello(tuple(specs))
        sections = []
        for j, key in enumerate(self._keys):
            ch = chans.get(key)
            if ch is None:
                continue
            n = len(ch)
            if n > self._sent[j]:
                sections.append(
                    Section(j, self._sent[j], np.asarray(ch[self._sent[j] : n], dtype=np.float64))
                )
                self._sent[j] = n
                self.sent += n
        self._data(sections)
