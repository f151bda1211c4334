"""The analyzer: blocks in, per-hop statuses, spectra and closed events out.

One :class:`Analyzer` is used identically by the live node (``analysis_node``) and the
offline command (``srm analyze``): both feed it :class:`srm_stand.bag_io.Block` objects
in arrival order, so they give the same numbers on the same data.

Per sensor, a contiguous stream of valid samples goes through

1. a causal band-pass (20-1500 Hz) whose output is buffered next to the raw samples,
2. a bounded :class:`~srm_analysis.spectra.FrameBuffer` cutting both into frames
   (``window_length`` samples every ``hop``),
3. per batch of completed frames, vectorised: STFT/PSD, dominant mode, kernel-smoothed
   mean at the frame centre, peak-to-peak and RMS of the band-passed pressure over the
   amplitude window centred on the frame, DC shift against the reference,
4. the sequential :class:`~srm_analysis.detection.Detector` (a few float operations per
   frame; frames that cannot change its state are skipped vectorised,
   :meth:`~srm_analysis.detection.Detector.update_batch`).

Offline (no spectra kept) only the PSD bins the dominant-mode search reads are formed.

Bad input never raises and never leaks into later results:

* NaN/Inf or absurd samples (outside ``[valid_min, valid_max]``): a SENSOR_FAULT status
  for the block; the samples are kept out of every frame (the stream restarts after them);
  the flag clears with the first clean frame.
* gap in ``first_index``: a GAP status and notice, the stream restarts at the new index.
* overlapping block: the already-seen samples are dropped; duplicate or older block:
  dropped (counted); an index that jumps back by more than ``reset_backjump`` s is a new
  record: open events are closed and the sensor state is reset.
* sample-rate change: notice, the stream restarts at the new rate.

Time: ``t = first_index / sample_rate`` (t = 0 at the record's first sample); a frame's
time is its centre sample. Stamps (ns) follow the blocks' header stamps.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from srm_analysis.detection import (
    FLAG_DC_SHIFT,
    FLAG_GAP,
    FLAG_OVERPRESSURE,
    FLAG_SENSOR_FAULT,
    FLAG_TRANSIENT,
    LEVEL_NAMES,
    DetectionConfig,
    Detector,
    Event,
)
from srm_analysis.envelope import SampleHistory, analyse_event
from srm_analysis.errors import AnalysisConfigError, AnalysisReferenceError
from srm_analysis.modes import (
    ModeTracker,
    axial_mode_numbers,
    dominant_mode,
    identify_mode,
    mode_bins,
    predicted_axial_modes,
)
from srm_analysis.smoothing import (
    BandPass,
    ModelReference,
    PressureReference,
    ReferenceCurve,
    equilibrium_pressure,
    kernel_weights,
    smooth_series,
)
from srm_analysis.spectra import FrameBuffer, StftConfig, StreamingSTFT, windows

__all__ = ['AnalysisConfig', 'Analyzer', 'FeedResult', 'Status', 'build_modes', 'build_reference']


_DETECTION = DetectionConfig()


@dataclass(frozen=True, slots=True)
class AnalysisConfig:
    """Every analysis setting (names = node parameters). Units: s, Hz, Pa (samples only for the
    two optional overrides ``window_length`` and ``hop``).

    Durations are converted per sensor from its sample rate (:meth:`for_rate`): the defaults
    give the same physical analysis (204.8 ms Hann frames every 51.2 ms, 4.88 Hz bins) at any
    rate from 2 kHz to 200 kHz.
    """

    window_duration: float = 0.2048
    hop_duration: float = 0.0512
    frequency_resolution: float = 0.0
    window_length: int = 0
    hop: int = 0
    window: str = 'hann'
    detrend: str = 'linear'
    band_low: float = 15.0
    band_high: float = 1500.0
    interpolation: str = 'gaussian'
    lobe_bins: int = 2
    bandpass_low: float = 20.0
    bandpass_high: float = 1500.0
    bandpass_order: int = 4
    smoothing_sigma: float = 0.02
    smoothing_mode: str = 'centred'
    amplitude_window: float = 0.1
    ignition_pressure: float = 2e6
    valid_min: float = -1e6
    valid_max: float = 2e8
    n_modes: int = 6
    mode_tolerance: float = 15.0
    reset_backjump: float = 1.0
    axial_tolerance: float = 0.15
    event_history: float = 6.0
    edge_bandwidth: float = 0.6
    # verdict thresholds: DetectionConfig's defaults (one place, detection.py)
    perturbed_threshold: float = _DETECTION.perturbed_threshold
    unstable_threshold: float = _DETECTION.unstable_threshold
    hysteresis: float = _DETECTION.hysteresis
    min_duration: float = _DETECTION.min_duration
    overpressure: float = _DETECTION.overpressure
    dc_shift_threshold: float = _DETECTION.dc_shift_threshold
    min_mean_pressure: float = _DETECTION.min_mean_pressure
    max_drop: float = _DETECTION.max_drop
    settle_time: float = _DETECTION.settle_time

    @classmethod
    def from_mapping(cls, values: dict[str, Any]) -> AnalysisConfig:
        """Config from a dict of known names (unknown names raise, naming them)."""
        known = {f.name for f in fields(cls)}
        bad = sorted(set(values) - known)
        if bad:
            raise AnalysisConfigError(f'unknown analysis parameter(s): {", ".join(bad)}')
        return cls(**values).validate()

    def stft(self) -> StftConfig:
        """The STFT part (of a config resolved for a rate, :meth:`for_rate`)."""
        det = None if self.detrend in ('', 'none', None) else self.detrend
        return StftConfig(nperseg=self.window_length, hop=self.hop, window=self.window, detrend=det)

    def detection(self) -> DetectionConfig:
        """The verdict part."""
        names = {f.name for f in fields(DetectionConfig)}
        return DetectionConfig(**{n: getattr(self, n) for n in names})

    @property
    def window_seconds(self) -> float:
        """Requested STFT window, s (``1 / frequency_resolution`` when that is set)."""
        return 1.0 / self.frequency_resolution if self.frequency_resolution > 0 else self.window_duration

    def validate(self, fs: float | None = None) -> AnalysisConfig:
        """Return self or raise :class:`AnalysisConfigError` naming the parameter.

        With ``fs``, also checks that the settings can be met at that rate
        (:meth:`for_rate` raises for what no fallback can fix).
        """
        for f in fields(self):
            v = getattr(self, f.name)
            # an infinite window, band edge or tolerance would only fail (OverflowError) at the first block
            if isinstance(v, float) and not math.isfinite(v) and f.name not in ('valid_min', 'valid_max'):
                raise AnalysisConfigError(f'{f.name} must be finite, got {v!r}')
        if not 1e-3 <= self.window_duration <= 60:
            raise AnalysisConfigError(
                f'window_duration must be in [0.001, 60] s, got {self.window_duration!r}'
            )
        if not 0 <= self.frequency_resolution <= 1000:
            raise AnalysisConfigError(
                f'frequency_resolution must be in [0, 1000] Hz (0: use window_duration), '
                f'got {self.frequency_resolution!r}'
            )
        if not 1e-4 <= self.hop_duration <= self.window_seconds:
            raise AnalysisConfigError(
                f'hop_duration must be in [0.0001 s, window {self.window_seconds:g} s], '
                f'got {self.hop_duration!r}'
            )
        for name in ('window_length', 'hop'):
            v = getattr(self, name)
            if not isinstance(v, int | np.integer) or isinstance(v, bool) or not 0 <= v <= 1 << 22:
                raise AnalysisConfigError(
                    f'{name} must be an integer in [0, 4194304] samples (0: from the duration), got {v!r}'
                )
        if self.window_length and self.hop:
            StftConfig(nperseg=self.window_length, hop=self.hop, window=self.window).validate()
        if self.detrend not in ('', 'none', None, 'constant', 'linear'):
            raise AnalysisConfigError(f'detrend must be one of none, constant, linear, got {self.detrend!r}')
        self.detection().validate()
        if not 0 <= self.band_low < self.band_high:
            raise AnalysisConfigError(
                f'band_low/band_high must satisfy 0 <= low < high, got '
                f'{self.band_low:g}, {self.band_high:g} Hz'
            )
        if not 0 <= self.lobe_bins <= 16:
            raise AnalysisConfigError(f'lobe_bins must be in [0, 16], got {self.lobe_bins}')
        if not 1 <= self.bandpass_order <= 10:
            raise AnalysisConfigError(f'bandpass_order must be in [1, 10], got {self.bandpass_order}')
        if not 0 < self.bandpass_low < self.bandpass_high:
            raise AnalysisConfigError(
                f'bandpass_low/bandpass_high must satisfy 0 < low < high, got '
                f'{self.bandpass_low:g}, {self.bandpass_high:g} Hz'
            )
        if not self.smoothing_sigma > 0:
            raise AnalysisConfigError(f'smoothing_sigma must be positive, got {self.smoothing_sigma!r}')
        if self.smoothing_mode not in ('centred', 'causal'):
            raise AnalysisConfigError(
                f"smoothing_mode must be 'centred' or 'causal', got {self.smoothing_mode!r}"
            )
        if not self.amplitude_window > 0:
            raise AnalysisConfigError(f'amplitude_window must be positive, got {self.amplitude_window!r}')
        if not self.valid_min < self.valid_max:
            raise AnalysisConfigError(
                f'valid_min must be below valid_max, got {self.valid_min:g} >= {self.valid_max:g}'
            )
        if not 1 <= self.n_modes <= 50:
            raise AnalysisConfigError(f'n_modes must be in [1, 50], got {self.n_modes}')
        if not self.reset_backjump > 0:
            raise AnalysisConfigError(f'reset_backjump must be positive, got {self.reset_backjump!r}')
        if not 0 < self.axial_tolerance < 0.5:
            raise AnalysisConfigError(
                f'axial_tolerance must be in (0, 0.5) of f_1, got {self.axial_tolerance!r}'
            )
        if not 0 <= self.event_history <= 600:
            raise AnalysisConfigError(f'event_history must be in [0, 600] s, got {self.event_history!r}')
        if not 0.05 <= self.edge_bandwidth <= 0.9:
            raise AnalysisConfigError(
                f'edge_bandwidth must be in [0.05, 0.9] of f, got {self.edge_bandwidth!r}'
            )
        if fs is not None:
            self.for_rate(fs)
        return self

    def for_rate(self, fs: float) -> tuple[AnalysisConfig, list[str]]:
        """This config in samples for a sensor sampled at ``fs`` Hz, and the fallbacks applied.

        ``window_length`` and ``hop`` (samples) come from ``window_duration`` (or
        ``frequency_resolution``) and ``hop_duration`` unless set (> 0). The hop is nudged
        by at most 2 % so that the window is a fast FFT length (factors 2, 3, 5) and a whole
        number of hops. Settings that cannot be met at this rate are reduced, each with a
        notice that says so: the smoothing kernel (+-4 sigma) and the amplitude window must
        fit in the window; band edges must stay below 0.45 fs.

        Raises
        ------
        AnalysisConfigError
            The rate is too low for any analysis (window under 16 samples, or the
            band-pass low edge not below 0.45 fs).
        """
        import scipy.fft

        notes: list[str] = []
        win_s = self.window_seconds
        if self.window_length and self.hop:
            n, hop = int(self.window_length), int(self.hop)
        else:
            hop0 = self.hop or max(1, round(self.hop_duration * fs))
            ratio = win_s / self.hop_duration
            if self.window_length:
                n, hop = int(self.window_length), min(int(hop0), int(self.window_length))
            elif abs(ratio - round(ratio)) < 1e-6 and round(ratio) >= 1:
                r = round(ratio)
                best = hop0
                for d in range(0, max(1, int(0.02 * hop0)) + 1):
                    cand = [
                        h for h in (hop0 - d, hop0 + d) if h >= 1 and scipy.fft.next_fast_len(r * h) == r * h
                    ]
                    if cand:
                        best = cand[0]
                        break
                hop, n = best, r * best
            else:
                n = max(1, round(win_s * fs))
                hop = min(hop0, n)
        if not self.bandpass_low < 0.45 * fs:
            raise AnalysisConfigError(
                f'bandpass_low {self.bandpass_low:g} Hz is not below 0.45 fs = {0.45 * fs:g} Hz at {fs:g} Hz'
            )
        if n < 16:
            raise AnalysisConfigError(
                f'window {win_s:g} s is {n} samples at {fs:g} Hz (at least 16 needed); '
                f'raise window_duration or the sample rate'
            )
        changes: dict[str, Any] = {'window_length': int(n), 'hop': int(hop)}
        half = n // 2 - 1
        sigma = self.smoothing_sigma
        max_sigma = (half if self.smoothing_mode == 'centred' else n - 1) / (4.0 * fs)
        if max(1, round(4.0 * sigma * fs)) > (half if self.smoothing_mode == 'centred' else n - 1):
            sigma = max(max_sigma, 1.0 / fs)
            notes.append(
                f'smoothing_sigma {self.smoothing_sigma:g} s: kernel (+-4 sigma) exceeds the {n / fs:.4g} s '
                f'window at {fs:g} Hz; using {sigma:.4g} s'
            )
            changes['smoothing_sigma'] = sigma
        if round(self.amplitude_window * fs) > n:
            aw = n / fs
            notes.append(
                f'amplitude_window {self.amplitude_window:g} s exceeds the {n / fs:.4g} s window '
                f'at {fs:g} Hz; '
                f'using {aw:.4g} s'
            )
            changes['amplitude_window'] = aw
        nyq = 0.45 * fs
        if self.bandpass_high > nyq:
            notes.append(
                f'bandpass_high {self.bandpass_high:g} Hz is above 0.45 fs at {fs:g} Hz; using {nyq:g} Hz'
            )
            changes['bandpass_high'] = nyq
        if self.band_high > nyq:
            notes.append(f'band_high {self.band_high:g} Hz is above 0.45 fs at {fs:g} Hz; using {nyq:g} Hz')
            changes['band_high'] = nyq
        if self.band_low >= changes.get('band_high', self.band_high):
            raise AnalysisConfigError(
                f'band_low {self.band_low:g} Hz is not below 0.45 fs = {nyq:g} Hz at {fs:g} Hz'
            )
        out = dataclasses.replace(self, **changes)
        out.stft().validate()
        return out, notes


@dataclass(slots=True)
class Status:
    """Verdict and measurements of one frame (or of a faulty block: ``frame_index = -1``).

    Units: s, ns, Hz, Pa, dimensionless ratios. ``psd`` (Pa^2/Hz) only when requested.
    """

    sensor_id: str
    frame_index: int
    time: float
    stamp_ns: int
    level: int
    flags: int
    armed: bool
    dominant_frequency: float
    dominant_amplitude: float
    amplitude_ratio: float
    peak_to_peak: float
    rms: float
    mean_pressure: float
    reference_pressure: float
    dc_shift: float
    dc_shift_relative: float
    mode_number: int
    mode_frequency: float
    sample_rate: float
    bin_spacing: float
    psd: np.ndarray | None = None
    window_length: int = 0  # samples of this sensor's frames (window_duration at its rate)
    hop: int = 0

    @property
    def level_name(self) -> str:
        """'STABLE', 'PERTURBED' or 'UNSTABLE'."""
        return LEVEL_NAMES[self.level]


@dataclass(slots=True)
class FeedResult:
    """What one block produced."""

    statuses: list[Status] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    notices: list[str] = field(default_factory=list)

    def extend(self, other: FeedResult) -> None:
        """Append another result."""
        self.statuses += other.statuses
        self.events += other.events
        self.notices += other.notices


_NAN = float('nan')
#: contiguous samples are analysed in pieces of this many hops (the history never runs ahead
#: of the frames by more, so an event is refined from what the live node holds at its close)
PIECE_HOPS = 64


@dataclass(slots=True)
class _FrameArrays:
    """Per-frame arrays of :meth:`_Sensor.frame_arrays` (one row per frame)."""

    psd: np.ndarray
    freq: np.ndarray
    amp: np.ndarray
    mean: np.ndarray
    p2p: np.ndarray
    rms: np.ndarray | None
    seg_min: np.ndarray
    peak: np.ndarray

    def row(self, i: int) -> _FrameArrays:
        """Frame ``i`` alone (views)."""
        r = slice(i, i + 1)
        return _FrameArrays(
            self.psd[r], self.freq[r], self.amp[r], self.mean[r], self.p2p[r],
            None if self.rms is None else self.rms[r], self.seg_min[r], self.peak[r],
        )


class _Collector:
    """Frames deferred by :meth:`Analyzer.feed_group`, stacked per sample rate and window.

    The stacking buffers are kept across calls (a fresh multi-MB array per burst costs page
    faults). A frame is copied once, into its row, when its sensor defers it.
    """

    def __init__(self) -> None:
        self._bufs: dict[tuple[float, int], tuple[np.ndarray, np.ndarray]] = {}
        self._fill: dict[tuple[float, int], int] = {}
        self.sensors: list[_Sensor] = []  # in deferral order

    def clear(self) -> None:
        self._fill.clear()
        self.sensors.clear()

    def row(self, sensor: _Sensor, raw: np.ndarray, bpf: np.ndarray) -> tuple[tuple[float, int], int]:
        """Copy one frame of ``sensor`` into the next row of its stack; (stack, row)."""
        assert sensor.fs is not None
        n = raw.shape[0]
        key = (sensor.fs, n)
        i = self._fill.get(key, 0)
        bufs = self._bufs.get(key)
        if bufs is None or bufs[0].shape[0] <= i:
            # rows one sample longer than the frame when hop == n: stacked rows must never look
            # like one span cut every hop samples (StreamingSTFT would share a mean across them)
            width = n + (1 if sensor.cfg.hop == n else 0)
            cap = max(8, 2 * i)
            new = (np.empty((cap, width)), np.empty((cap, width)))
            if bufs is not None:
                new[0][:i] = bufs[0][:i]
                new[1][:i] = bufs[1][:i]
            self._bufs[key] = bufs = new
        bufs[0][i, :n] = raw
        bufs[1][i, :n] = bpf
        self._fill[key] = i + 1
        self.sensors.append(sensor)
        return key, i

    def rows(self, key: tuple[float, int], i: int, count: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """Rows ``i .. i + count - 1`` of stack ``key`` (raw, band-passed)."""
        n = key[1]
        raw, bpf = self._bufs[key]
        return raw[i : i + count, :n], bpf[i : i + count, :n]


class _Sensor:
    """State of one sensor (see :class:`Analyzer`)."""

    def __init__(self, owner: Analyzer, sensor_id: str) -> None:
        self.owner = owner
        self.sensor_id = sensor_id
        self.cfg = owner.config
        self.detector = Detector(self.cfg.detection(), sensor_id)
        self.tracker = ModeTracker(tolerance=self.cfg.mode_tolerance)
        self.fs: float | None = None
        self.fallbacks: list[str] = []
        self.to_refine: list[Event] = []  # closed, not refined yet
        self.refined: list[Event] = []  # refined, not returned yet
        self.notes: list[str] = []  # notices that change results (fallbacks), kept for the summary
        self.unanalysable = ''
        self.expected: int | None = None  # next record index expected
        self.seg_start = 0  # record index of the current stream's first sample
        self.anchor = (0, 0)  # (record index, stamp ns) of the last block
        self.frame_count = 0
        self.prev_mean = _NAN
        self.prev_t = _NAN
        self.t_ignition: float | None = None
        self.prev_ign = (_NAN, _NAN)
        self.fault = False
        self.last_t = _NAN
        self.last_stamp = 0
        self.counts = {
            'blocks': 0,
            'samples': 0,
            'frames': 0,
            'gaps': 0,
            'missing_samples': 0,
            'invalid_samples': 0,
            'fault_blocks': 0,
            'duplicates': 0,
            'overlaps': 0,
            'rate_changes': 0,
            'restarts': 0,
            'new_records': 0,
        }
        self.max_ratio = (0.0, _NAN, _NAN)  # ratio, time, frequency (armed frames)
        self.max_dc = (_NAN, _NAN, _NAN)  # relative, absolute, time (armed frames)
        self.max_pressure = _NAN
        #: (first frame, stack, row, result) of a frame deferred by Analyzer.feed_group
        self.deferred: tuple[int, tuple[float, int], int, FeedResult] | None = None
        self._may_defer = False  # in the plain path of feed: nothing follows the frames
        #: (block, samples, band-passed, filter state) of Analyzer._prefilter, for feed
        self.ready: tuple[Any, np.ndarray, np.ndarray, np.ndarray] | None = None

    # ----------------------------------------------------------------- set-up
    def _configure(self, fs: float) -> str | None:
        try:
            self.cfg, self.fallbacks = self.owner.config.for_rate(fs)
            self.detector.config = self.cfg.detection().validate()
            self.stft = StreamingSTFT(self.cfg.stft(), fs)
            self.bandpass = BandPass(
                low=self.cfg.bandpass_low, high=self.cfg.bandpass_high, fs=fs, order=self.cfg.bandpass_order
            )
        except AnalysisConfigError as exc:
            self.fs = None
            self.unanalysable = f'cannot analyse at {fs:g} Hz: {exc}'
            return f'{self.sensor_id}: {self.unanalysable}'
        self.unanalysable = ''
        self.fs = fs
        n = self.cfg.window_length
        self.buffer = FrameBuffer(n, self.cfg.hop, channels=2)
        self.history = SampleHistory(fs, self.cfg.event_history)
        try:
            self.mode_slice = mode_bins(
                self.stft.nbins,
                bin_spacing=self.stft.bin_spacing,
                band=(self.cfg.band_low, self.cfg.band_high),
                lobe_bins=self.cfg.lobe_bins,
            )
        except AnalysisConfigError as exc:
            self.fs = None
            self.unanalysable = f'cannot analyse at {fs:g} Hz: {exc}'
            return f'{self.sensor_id}: {self.unanalysable}'
        w = kernel_weights(sigma=self.cfg.smoothing_sigma, fs=fs, mode=self.cfg.smoothing_mode)
        if self.cfg.smoothing_mode == 'centred':
            h = len(w) // 2
            self.k_slice = slice(n // 2 - h, n // 2 + h + 1)
            self.mean_offset = 0.0
        else:
            self.k_slice = slice(n - len(w), n)
            self.mean_offset = (n - 1 - n // 2) / fs
        self.kernel = w
        g = math.gcd(self.cfg.hop, n)
        target = max(1, round(0.02 * fs))
        divisors = [d for d in range(1, g + 1) if g % d == 0 and d <= target]
        self.seg_aligned = bool(divisors) and divisors[-1] >= target // 4
        self.seg_len = divisors[-1] if self.seg_aligned else target
        self.n_seg = max(1, n // self.seg_len)
        self.detector.frame_period = self.cfg.hop / fs
        na = round(self.cfg.amplitude_window * fs)
        a0 = n // 2 - na // 2
        self.a_slice = slice(a0, a0 + na)
        self.peak_segs = slice(a0 // self.seg_len, -(-(a0 + na) // self.seg_len))
        return None

    def _restart(self, index: int) -> None:
        """Start a new contiguous stream at record ``index`` (filters and frames reset)."""
        self.refine_now()  # before the history forgets their samples
        self.seg_start = index
        self.expected = index
        if self.fs is not None:
            self.buffer.reset()
            self.bandpass.reset()
            self.history.reset(index)
        self.prev_mean = self.prev_t = _NAN
        self.prev_ign = (_NAN, _NAN)
        self.counts['restarts'] += 1

    def _new_record(self, result: FeedResult, reason: str) -> None:
        ev = self.finish(reason)
        if ev is not None:
            result.events.append(ev)
        self.t_ignition = None

    def _short_record(self) -> None:
        """Fallback for a record shorter than one window: one window as long as the record."""
        n = self.buffer.buffered if self.fs is not None else 0
        if self.counts['frames'] or n < 16 or self.fs is None:
            return
        fs = self.fs
        raw = self.buffer._buf[0, :n].copy()
        sub_cfg = dataclasses.replace(self.owner.config, window_length=n, hop=max(1, n // 4))
        sub = Analyzer(sub_cfg, reference=self.owner.reference, modes=self.owner.modes, keep_statuses=False)
        from srm_stand.bag_io import Block

        i0, s0 = self.anchor
        sub.feed(
            Block(
                stamp_ns=int(s0 + round((self.seg_start - i0) * 1e9 / fs)),
                sensor_id=self.sensor_id,
                frame_id='',
                quantity='pressure',
                unit='Pa',
                sample_rate=fs,
                first_index=self.seg_start,
                samples=raw,
            )
        )
        sub.finish('end_of_data')
        ss = sub._sensors[self.sensor_id]
        if not ss.counts['frames']:
            return
        self.notes.append(
            f'{self.sensor_id}: record of {n / fs:.4g} s is shorter than the '
            f'{self.cfg.window_length / fs:.4g} s '
            f'window: analysed with one {n / fs:.4g} s window ({fs / n:.3g} Hz bins; fallback)'
        )
        self.notes += [x for x in ss.notes if x not in self.notes]
        self.detector.events += ss.detector.events
        self.counts['frames'] = ss.counts['frames']
        self.max_ratio, self.max_dc, self.max_pressure = ss.max_ratio, ss.max_dc, ss.max_pressure
        self.tracker, self.t_ignition, self.cfg = ss.tracker, ss.t_ignition, ss.cfg

    def finish(self, reason: str) -> Event | None:
        """Close the open event (refined) at end of data / shutdown / new record."""
        if reason == 'end_of_data':
            self._short_record()
        ev = self.detector.finish(self.last_t, self.last_stamp, reason)
        if ev is not None:
            self.refine(ev)
        return ev

    def refine_now(self) -> None:
        """Refine the events closed since the last call (kept for :meth:`take_refined`)."""
        while self.to_refine:
            ev = self.to_refine.pop(0)
            self.refine(ev)
            self.refined.append(ev)

    def take_refined(self) -> list[Event]:
        """The closed events, refined, in closing order (and forget them)."""
        self.refine_now()
        out, self.refined = self.refined, []
        return out

    def refine(self, ev: Event) -> None:
        """Edges, rates and mode kind of a closed event from its oscillation's envelope."""
        cfg = self.cfg
        ev.detect_start, ev.detect_end = ev.start, ev.end
        f0 = ev.median_frequency
        kind, k, fk = identify_mode(f0, self.owner.modes, cfg.axial_tolerance)
        ev.mode_kind = kind
        ev.nearest_mode, ev.nearest_mode_frequency = k, fk
        if self.fs is None or cfg.event_history <= 0:
            ev.notes.append('no sample history kept (event_history 0): zone edges from the frames')
            return
        hist = self.history
        # live, the newest sample at close is at least half a window after detect_end: the
        # same span offline, so both give the same numbers
        margin = cfg.window_length / self.fs
        t_a = ev.detect_start - margin - 0.1
        t_b = ev.detect_end + 0.5 * margin - 2.0 / self.fs
        x, t0 = hist.get(t_a, t_b)
        if x.size < 16 or not math.isfinite(f0):
            ev.notes.append('no samples or no frequency for the envelope: zone edges from the frames')
            return
        thr = cfg.unstable_threshold if ev.level >= 2 else cfg.perturbed_threshold
        # the envelope maximum lies within the amplitude window of the frame of peak ratio
        search = (ev.peak_time - cfg.amplitude_window, ev.peak_time + cfg.amplitude_window)
        # kernel-smoothed mean at about 2 kHz (the kernel passes nothing above 30 Hz), back to
        # the history rate by linear interpolation
        qm = max(1, int(hist.fs // 2000))
        m = x.size // qm * qm
        if m >= 2 * qm:
            xm = np.einsum('ij->i', x[:m].reshape(-1, qm)) / qm
            tm = (np.arange(xm.size) * qm + (qm - 1) / 2.0) / hist.fs
            mean = np.interp(
                np.arange(x.size) / hist.fs, tm, smooth_series(xm, sigma=cfg.smoothing_sigma, fs=hist.fs / qm)
            )
        else:
            mean = smooth_series(x, sigma=cfg.smoothing_sigma, fs=hist.fs)
        res = analyse_event(
            x,
            fs=hist.fs,
            t0=t0,
            f0=f0,
            threshold=thr,
            mean=mean,
            bandwidth=cfg.edge_bandwidth,
            broadband=(cfg.bandpass_low, cfg.bandpass_high),
            search=search,
        )
        if res.peak_ratio < thr and ev.level >= 2 and res.peak_ratio >= cfg.perturbed_threshold:
            thr = cfg.perturbed_threshold  # the envelope never reaches UNSTABLE: PERTURBED edges
            res = analyse_event(
                x,
                fs=hist.fs,
                t0=t0,
                f0=f0,
                threshold=thr,
                mean=mean,
                bandwidth=cfg.edge_bandwidth,
                broadband=(cfg.bandpass_low, cfg.bandpass_high),
                search=search,
            )
        ev.notes += list(res.notes)
        ev.growth_rate, ev.growth_model, ev.decay_rate = res.growth_rate, res.growth_model, res.decay_rate
        ev.limit_amplitude_ratio = res.limit_amplitude_ratio
        ev.envelope_frequency, ev.frequency_drift = res.frequency, res.frequency_drift
        if math.isfinite(res.start) and math.isfinite(res.end):
            if res.start_clipped and t0 > ev.detect_start:
                ev.notes.append(
                    f'the kept history (event_history {cfg.event_history:g} s) starts after the '
                    'zone: start from the frames'
                )
            else:
                ev.start = res.start
                ev.start_stamp_ns = self._stamp(res.start * self.fs)
            ev.end = res.end
            ev.end_stamp_ns = self._stamp(res.end * self.fs)
            ev.edge_method = 'envelope'
            ev.edge_threshold = thr

    # ----------------------------------------------------------------- status helpers
    def _stamp(self, index: float) -> int:
        i0, s0 = self.anchor
        return int(s0 + round((index - i0) * 1e9 / self.fs)) if self.fs else s0

    def _flag_status(self, index: int, flags: int) -> Status:
        t = index / self.fs if self.fs else _NAN
        return Status(
            self.sensor_id,
            -1,
            t,
            self._stamp(index),
            self.detector.level,
            flags,
            False,
            _NAN,
            _NAN,
            _NAN,
            _NAN,
            _NAN,
            _NAN,
            _NAN,
            _NAN,
            _NAN,
            0,
            _NAN,
            self.fs or _NAN,
            self.stft.bin_spacing if self.fs else _NAN,
        )

    # ----------------------------------------------------------------- blocks
    def plain_samples(self, block: Any) -> np.ndarray | None:
        """The samples of ``block`` (float64) if :meth:`feed` will take them as one piece of valid
        samples continuing this sensor's stream (its plain path); else None."""
        if self.fs is None or self.expected is None:
            return None
        try:
            if float(block.sample_rate) != self.fs or int(block.first_index) != self.expected:
                return None
            x = np.asarray(block.samples, dtype=np.float64).ravel()
        except (TypeError, ValueError, OverflowError):
            return None
        cfg = self.cfg
        if not (0 < x.size <= PIECE_HOPS * cfg.hop and x.min() >= cfg.valid_min and x.max() <= cfg.valid_max):
            return None
        return x

    def feed(self, block: Any, result: FeedResult) -> None:
        cfg = self.cfg
        fs = float(block.sample_rate)
        ready, self.ready = self.ready, None
        if ready is not None and ready[0] is block:
            x = ready[1]  # its band-pass too, computed with the other sensors' (Analyzer._prefilter)
        else:
            ready = None
            x = np.asarray(block.samples, dtype=np.float64).ravel()
        first = int(block.first_index)
        self.counts['blocks'] += 1
        if not (np.isfinite(fs) and fs > 0):
            result.notices.append(f'{self.sensor_id}: block at index {first} has sample_rate {fs!r}; ignored')
            return
        if x.size == 0:
            return
        if self.fs is None or fs != self.fs:
            if self.fs is not None:
                self.counts['rate_changes'] += 1
                result.notices.append(
                    f'{self.sensor_id}: sample rate changed from {self.fs:g} to {fs:g} Hz at '
                    f'index {first}; analysis restarts'
                )
            err = self._configure(fs)
            if err is not None:
                result.notices.append(err)
                return
            for note in self.fallbacks:
                msg = f'{self.sensor_id}: {note}'
                if msg not in self.notes:
                    self.notes.append(msg)
                    result.notices.append(msg)
            self._restart(first)
        end = first + x.size
        assert self.expected is not None
        if end <= self.expected:
            if self.expected - first > cfg.reset_backjump * fs:
                self.counts['new_records'] += 1
                result.notices.append(
                    f'{self.sensor_id}: first_index jumped back from {self.expected} to {first}; new record'
                )
                self._new_record(result, 'new_record')
                self._restart(first)
            else:
                self.counts['duplicates'] += 1
                result.notices.append(
                    f'{self.sensor_id}: duplicate or out-of-order block at index {first} '
                    f'(expected {self.expected}); dropped'
                )
                return
        elif first < self.expected:
            self.counts['overlaps'] += 1
            x = x[self.expected - first :]
            first = self.expected
        elif first > self.expected:
            missing = first - self.expected
            self.counts['gaps'] += 1
            self.counts['missing_samples'] += missing
            result.notices.append(
                f'{self.sensor_id}: gap of {missing} samples ({missing / fs * 1e3:.1f} ms) '
                f'before index {first}; window restarts'
            )
            self._restart(first)
            self.anchor = (first, int(block.stamp_ns))
            result.statuses.append(self._flag_status(first, FLAG_GAP))
        self.anchor = (int(block.first_index), int(block.stamp_ns))
        self.counts['samples'] += x.size
        # min/max propagate NaN, so one comparison each tells whether every sample is valid
        lo, hi = x.min(), x.max()
        if not (lo >= cfg.valid_min and hi <= cfg.valid_max):
            bad = ~np.isfinite(x)
            bad |= x < cfg.valid_min
            bad |= x > cfg.valid_max
            self.counts['invalid_samples'] += int(bad.sum())
            self.counts['fault_blocks'] += 1
            if not self.fault:
                result.notices.append(
                    f'{self.sensor_id}: {int(bad.sum())} invalid sample(s) (NaN/Inf or outside '
                    f'[{cfg.valid_min:g}, {cfg.valid_max:g}] Pa) in block at index {first}'
                )
            # Clean runs between bad samples; each bad run restarts the stream after it. The
            # fault is raised only after a bad run: frames completed by a clean prefix of the
            # block precede the fault, and the first frame after it carries SENSOR_FAULT.
            d = np.diff(np.concatenate(([1], bad.view(np.int8), [1])))
            for s, e in zip(np.flatnonzero(d == -1), np.flatnonzero(d == 1), strict=True):
                if s > 0:
                    self._restart(first + int(s))
                    self.fault = True
                self._process(x[s:e], result)
            if bad[-1]:
                self._restart(end)
                self.fault = True
            result.statuses.append(self._flag_status(end - 1, FLAG_SENSOR_FAULT))
            self.expected = end
            return
        self._may_defer = True
        try:
            self._process(x, result, band_passed=None if ready is None else (ready[2], ready[3]))
        finally:
            self._may_defer = False
        self.expected = end

    def _process(
        self, x: np.ndarray, result: FeedResult, *, band_passed: tuple[np.ndarray, np.ndarray] | None = None
    ) -> None:
        """Contiguous valid samples continuing the current stream; ``band_passed``: their
        band-pass and the filter's next state, computed already (one piece only)."""
        if x.size == 0:
            return
        # pieces of at most 16 hops: the history never runs far ahead of the frames (an event
        # is refined from what the live node would hold when it closes)
        step = PIECE_HOPS * self.cfg.hop
        for a in range(0, x.size, step):
            piece = x[a : a + step]
            if band_passed is not None and x.size <= step:
                bp = band_passed[0]
                self.bandpass.restore(band_passed[1])
            else:
                bp = self.bandpass(piece)
            self.history.push(piece)
            for first_frame, view in self.buffer.push((piece, bp)):
                self._frames(first_frame, view[0], view[1], result)

    def _frames(self, first_frame: int, raw: np.ndarray, bpf: np.ndarray, result: FeedResult) -> None:
        """Frames ``first_frame ..``: rows of ``raw`` and ``bpf``, cut from one span (FrameBuffer)."""
        if self.deferred is not None:
            self.run_deferred()
        collect = self.owner._collect
        if collect is not None and self._may_defer and raw.shape[0] == 1:
            # One frame of a burst (Analyzer.feed_group): its arrays are computed with the other
            # sensors' frames. Deferred only on the plain path, where nothing follows it in feed.
            key, row = collect.row(self, raw[0], bpf[0])
            self.deferred = (first_frame, key, row, result)
            return
        self.finish_frames(first_frame, self.frame_arrays(raw, bpf, spanned=True), result)

    def run_deferred(self) -> None:
        """The deferred frame of :meth:`_frames`, alone."""
        assert self.deferred is not None and self.owner._collect is not None
        first_frame, key, row, result = self.deferred
        self.deferred = None
        raw, bpf = self.owner._collect.rows(key, row)
        self.finish_frames(first_frame, self.frame_arrays(raw, bpf, spanned=False), result)

    def frame_arrays(self, raw: np.ndarray, bpf: np.ndarray, *, spanned: bool) -> _FrameArrays:
        """What each frame (row) gives on its own: PSD, dominant mode, means, amplitudes.

        ``spanned``: the rows are cut from one span every ``hop`` samples (one sensor's frames:
        segment sums shared by the overlapping frames); otherwise any rows, e.g. one frame of
        each of several sensors at this rate (:meth:`Analyzer.feed_group`). Both give the same
        numbers for the same frame (the same reductions over the same segments).
        """
        cfg = self.cfg
        n = cfg.window_length
        # Without spectra to publish, only the dominant-mode band of the PSD is formed.
        bins = None if self.owner.keep_psd else self.mode_slice
        psd = self.stft.psd_bins(raw, bins)  # a work-buffer view: copied by finish_frames if kept
        freq, amp = dominant_mode(
            psd,
            bin_spacing=self.stft.bin_spacing,
            band=(cfg.band_low, cfg.band_high),
            lobe_bins=cfg.lobe_bins,
            interpolation=cfg.interpolation,
            first_bin=0 if bins is None else bins.start,
            nbins=self.stft.nbins,
        )
        seg_a = bpf[:, self.a_slice]
        p2p = seg_a.max(axis=1) - seg_a.min(axis=1)
        keep = self.owner.keep_statuses
        k = raw.shape[0]
        if spanned or k == 1:
            mean = np.einsum('ij,j->i', raw[:, self.k_slice], self.kernel)  # no BLAS threads
            rms = np.einsum('ij,ij->i', seg_a, seg_a) if keep else None  # statuses only
        else:
            # row by row: einsum sums rows longer than its 8192-element buffer in chunks that
            # depend on the array's layout, and a frame must give the same numbers either way
            mean = np.empty(k)
            rms = np.empty(k) if keep else None
            for i in range(k):
                mean[i : i + 1] = np.einsum('ij,j->i', raw[i : i + 1, self.k_slice], self.kernel)
                if rms is not None:
                    rms[i : i + 1] = np.einsum('ij,ij->i', seg_a[i : i + 1], seg_a[i : i + 1])
        if rms is not None:
            rms = np.sqrt(rms / seg_a.shape[1])
        # Quasi-steady: no short average (seg_len samples: <= 20 ms, hop-aligned; 12.8 ms at the
        # defaults) in the frame below (1 - max_drop) x mean.
        if self.seg_aligned and spanned:
            # segment means once over the contiguous span of the batch, shared by overlapping frames
            span = np.lib.stride_tricks.as_strided(
                raw, shape=((k - 1) * cfg.hop + n,), strides=(raw.strides[1],)
            )
            segs = span.reshape(-1, self.seg_len)
            step = cfg.hop // self.seg_len
            seg_min = windows(segs.mean(axis=1), n // self.seg_len, step).min(axis=1)
            # OVERPRESSURE: largest sample of the segments covering the amplitude window
            peak = windows(segs.max(axis=1), n // self.seg_len, step)[:, self.peak_segs].max(axis=1)
        elif self.seg_aligned:
            segs = raw.reshape(k, n // self.seg_len, self.seg_len)
            seg_min = segs.mean(axis=2).min(axis=1)
            peak = segs.max(axis=2)[:, self.peak_segs].max(axis=1)
        else:
            segs = raw[:, : self.n_seg * self.seg_len].reshape(k, self.n_seg, self.seg_len)
            seg_min = segs.mean(axis=2).min(axis=1)
            peak = raw[:, self.a_slice].max(axis=1)
        return _FrameArrays(psd, freq, amp, mean, p2p, rms, seg_min, peak)

    def finish_frames(self, first_frame: int, a: _FrameArrays, result: FeedResult) -> None:
        """The sequential part of frames ``first_frame ..`` (ignition, reference, verdict,
        tracker, statuses) from their :meth:`frame_arrays`."""
        cfg, fs, det = self.cfg, self.fs, self.detector
        assert fs is not None
        psd, freq, amp, mean, p2p, rms, seg_min, peak = (
            a.psd, a.freq, a.amp, a.mean, a.p2p, a.rms, a.seg_min, a.peak
        )
        k = mean.shape[0]
        n = cfg.window_length
        centre = self.seg_start + (first_frame + np.arange(k)) * cfg.hop + n // 2
        t = centre / fs
        t_mean = t + self.mean_offset
        with np.errstate(divide='ignore', invalid='ignore'):
            ratio = p2p / mean
        # Ignition time (for reference curves): first crossing of ignition_pressure.
        if self.t_ignition is None:
            above = np.flatnonzero(mean >= cfg.ignition_pressure)
            if above.size:
                i = int(above[0])
                pm, tm = (mean[i - 1], t_mean[i - 1]) if i > 0 else self.prev_ign
                if np.isfinite(pm) and pm < mean[i]:
                    self.t_ignition = float(
                        tm + (cfg.ignition_pressure - pm) / (mean[i] - pm) * (t_mean[i] - tm)
                    )
                else:
                    self.t_ignition = float(t_mean[i])
        self.prev_ign = (float(mean[-1]), float(t_mean[-1]))
        ref_obj = self.owner.reference
        if ref_obj is None:
            p_ref = np.full(k, np.nan)
        elif ref_obj.kind == 'model':
            p_ref = ref_obj.value(t_mean)
        elif self.t_ignition is None:
            p_ref = np.full(k, np.nan)
        else:
            p_ref = ref_obj.value(t_mean - self.t_ignition)
        dc = mean - p_ref
        with np.errstate(divide='ignore', invalid='ignore'):
            dc_rel = dc / p_ref
        quasi = (mean >= cfg.min_mean_pressure) & (seg_min >= (1.0 - cfg.max_drop) * mean)
        mode_k, mode_f = axial_mode_numbers(freq, self.owner.modes, cfg.axial_tolerance)
        i0, s0 = self.anchor
        stamps = s0 + np.round((centre - i0) * (1e9 / fs)).astype(np.int64)
        dc_flag = np.where(np.abs(dc_rel) >= cfg.dc_shift_threshold, FLAG_DC_SHIFT, 0)
        base_flags = np.where(peak >= cfg.overpressure, FLAG_OVERPRESSURE, 0) | dc_flag
        if self.fault:
            base_flags[0] |= FLAG_SENSOR_FAULT
            self.fault = False  # a clean frame clears the fault
        # The verdict is sequential (hysteresis, minimum duration); frames that cannot change
        # it are skipped vectorised, the rest go through Detector.update one by one.
        levels, armed_a, closed = det.update_batch(
            t=t,
            stamp_ns=stamps,
            ratio=ratio,
            quasi_steady=quasi,
            frequency=freq,
            p2p=p2p,
            mean=mean,
            dc=dc,
            dc_rel=dc_rel,
            flags=base_flags,
            mode_number=mode_k,
            mode_frequency=mode_f,
        )
        self.to_refine += closed  # refined after the block (statuses first: Analyzer.feed)
        flags = np.where(armed_a, base_flags, (base_flags & ~FLAG_DC_SHIFT) | FLAG_TRANSIENT)
        if armed_a.any():
            ra = np.where(armed_a, ratio, -np.inf)
            jm = int(np.argmax(ra))
            if ra[jm] > self.max_ratio[0]:
                self.max_ratio = (float(ratio[jm]), float(t[jm]), float(freq[jm]))
            da = np.where(armed_a & np.isfinite(dc_rel), np.abs(dc_rel), -np.inf)
            jd = int(np.argmax(da))
            if np.isfinite(da[jd]) and not da[jd] <= abs(self.max_dc[0]):
                self.max_dc = (float(dc_rel[jd]), float(dc[jd]), float(t[jd]))
            self.tracker.update_batch(t[armed_a], freq[armed_a], amp[armed_a])
        if self.owner.keep_statuses:
            keep_psd = self.owner.keep_psd
            bin_spacing = self.stft.bin_spacing
            sid = self.sensor_id
            fc = self.frame_count
            for j, row in enumerate(
                zip(
                    t.tolist(),
                    stamps.tolist(),
                    levels.tolist(),
                    flags.tolist(),
                    armed_a.tolist(),
                    freq.tolist(),
                    amp.tolist(),
                    ratio.tolist(),
                    p2p.tolist(),
                    rms.tolist(),  # type: ignore[union-attr]
                    mean.tolist(),
                    p_ref.tolist(),
                    dc.tolist(),
                    dc_rel.tolist(),
                    mode_k.tolist(),
                    mode_f.tolist(),
                    strict=True,
                )
            ):
                result.statuses.append(
                    Status(
                        sid, fc + j, *row, fs, bin_spacing, psd[j].copy() if keep_psd else None, n, cfg.hop
                    )
                )
        pk = float(peak.max())
        if not pk <= self.max_pressure:
            self.max_pressure = pk
        self.frame_count += k
        self.counts['frames'] += k
        self.last_t, self.last_stamp = float(t[-1]), int(stamps[-1])

    def _track_info(self, tr: dict[str, float]) -> dict[str, Any]:
        """A mode track with what it is (axial_mode_frequency None unless axial: JSON-stable)."""
        kind, k, fk = identify_mode(tr['mean_frequency'], self.owner.modes, self.cfg.axial_tolerance)
        return {**tr, 'mode_kind': kind, 'axial_mode': k, 'axial_mode_frequency': fk if k else None}

    def status(self) -> str:
        """'analysed', or why not (``'not analysed: ...'``): no frame at all is not a result."""
        if self.counts['frames'] > 0:
            return 'analysed'
        if self.unanalysable:
            return f'not analysed: {self.unanalysable}'
        if self.fs is None:
            return 'not analysed: no valid block'
        have = self.counts['samples'] / self.fs
        return (
            f'not analysed: {have:.3g} s of contiguous samples, shorter than one '
            f'{self.cfg.window_length / self.fs:.4g} s window'
        )

    def summary(self) -> dict[str, Any]:
        events = [e.as_dict() for e in self.detector.events]
        return {
            'sensor_id': self.sensor_id,
            'sample_rate': self.fs,
            'events': events,
            'zones': [
                {
                    'event_id': e['event_id'],
                    'start': e['start'],
                    'end': e['end'],
                    'level': e['level_name'],
                    'peak_frequency': e['peak_frequency'],
                    'median_frequency': e['median_frequency'],
                    'nearest_mode': e['nearest_mode'],
                    'mode_kind': e['mode_kind'],
                    'growth_rate': e['growth_rate'],
                    'decay_rate': e['decay_rate'],
                }
                for e in events
            ],
            'max_amplitude_ratio': self.max_ratio[0],
            'max_amplitude_ratio_time': self.max_ratio[1],
            'max_amplitude_ratio_frequency': self.max_ratio[2],
            'max_dc_shift_relative': self.max_dc[0],
            'max_dc_shift': self.max_dc[1],
            'max_dc_shift_time': self.max_dc[2],
            'max_pressure': self.max_pressure,
            't_ignition': self.t_ignition,
            'mode_tracks': [self._track_info(tr) for tr in self.tracker.tracks()],
            'status': self.status(),
            'settings': None
            if self.fs is None
            else {
                'window_length': self.cfg.window_length,
                'hop': self.cfg.hop,
                'window_duration': self.cfg.window_length / self.fs,
                'hop_duration': self.cfg.hop / self.fs,
                'bin_spacing': self.fs / self.cfg.window_length,
                'smoothing_sigma': self.cfg.smoothing_sigma,
                'amplitude_window': self.cfg.amplitude_window,
            },
            'notes': list(self.notes),
            'counts': dict(self.counts),
        }


class Analyzer:
    """Streaming instability analysis of every pressure sensor of a record.

    Parameters
    ----------
    config : AnalysisConfig
        Settings (validated here).
    reference : PressureReference, optional
        DC-shift reference (model equilibrium pressure or a nominal firing's curve).
    modes : array of float, optional
        Predicted axial mode frequencies, Hz.
    keep_psd : bool
        Attach each frame's PSD to its :class:`Status` (the live node publishes it).
    keep_statuses : bool
        Return per-frame statuses (False: events, notices and the summary only; faster).
    """

    def __init__(
        self,
        config: AnalysisConfig | None = None,
        *,
        reference: PressureReference | None = None,
        modes: Iterable[float] | None = None,
        keep_psd: bool = False,
        keep_statuses: bool = True,
    ) -> None:
        self.config = (config or AnalysisConfig()).validate()
        self.reference = reference
        self.modes = np.asarray(list(modes) if modes is not None else [], dtype=np.float64)
        self.keep_psd = keep_psd
        self.keep_statuses = keep_statuses
        #: closed events wait for :meth:`refine_pending` instead of coming back from :meth:`feed`
        self.defer_refinement = False
        self._sensors: dict[str, _Sensor] = {}
        self._collect: _Collector | None = None  # during feed_group only
        self._collector = _Collector()

    @property
    def sensors(self) -> list[str]:
        """Sensor ids seen so far."""
        return list(self._sensors)

    def samples_to_frame(self, sensor_id: str) -> int:
        """Samples ``sensor_id`` still needs before its next STFT frame completes.

        0 for a sensor not seen or not configured yet (feed at once). The live node holds the
        blocks that complete no frame and feeds them with the one that does: fewer, larger
        feeds, the same statuses at the same time.
        """
        s = self._sensors.get(sensor_id)
        if s is None or s.fs is None:
            return 0
        return max(0, s.buffer.nperseg - s.buffer.buffered)

    def feed(self, block: Any) -> FeedResult:
        """Analyse one block (``srm_stand.bag_io.Block`` or anything with its attributes). Never raises
        on bad data: problems come back as notices and flagged statuses."""
        result = FeedResult()
        sensor = self._feed_sensor(block, result)
        if not self.defer_refinement and (sensor.to_refine or sensor.refined):
            result.events += sensor.take_refined()
        return result

    def _feed_sensor(self, block: Any, result: FeedResult) -> _Sensor:
        sid = str(getattr(block, 'sensor_id', '') or '')
        sensor = self._sensors.get(sid)
        if sensor is None:
            sensor = self._sensors[sid] = _Sensor(self, sid)
        try:
            sensor.feed(block, result)
        except (ValueError, TypeError, ArithmeticError) as exc:  # malformed content (e.g. index 2^64-1)
            failure: Exception = exc
            if sensor.deferred is not None:  # feed_group: the deferred frame came before the failure
                try:
                    sensor.run_deferred()
                except (ValueError, TypeError, ArithmeticError) as first:
                    failure = first
                sensor.deferred = None
            self._rejected(sensor, block, result, failure)
        return sensor

    @staticmethod
    def _rejected(sensor: _Sensor, block: Any, result: FeedResult, exc: Exception) -> None:
        result.notices.append(
            f'{sensor.sensor_id}: block at index {getattr(block, "first_index", "?")} rejected '
            f'({type(exc).__name__}: {exc})'
        )
        sensor.fs = None  # reconfigure and restart on the next block

    def feed_group(self, blocks: Sequence[Any]) -> list[FeedResult]:
        """Blocks of different sensors that arrived together (one DAQ burst): one result each.

        The results are those of :meth:`feed` on each block in turn, bit for bit (tested):
        a block that completes exactly one frame of its sensor, as a live burst does, defers
        that frame; the deferred frames of the sensors at one rate then go through one stacked
        pass (detrend, FFT, dominant mode, means, amplitudes), and each sensor's sequential
        part (verdict, tracker, statuses) runs in block order. One Python pass instead of one
        per sensor: about half the CPU time of an 8-channel burst at 100 kHz. A sensor present
        twice: the blocks are fed in turn.
        """
        sids = [str(getattr(b, 'sensor_id', '') or '') for b in blocks]
        if len(blocks) < 2 or len(set(sids)) < len(sids):
            return [self.feed(b) for b in blocks]
        self._prefilter(blocks)
        collect = self._collect = self._collector
        collect.clear()
        results = [FeedResult() for _ in blocks]
        fed: list[tuple[_Sensor, Any, FeedResult]] = []
        try:
            # frames defer only inside feed (_may_defer); run_deferred reads the stacks after
            for block, result in zip(blocks, results, strict=True):
                fed.append((self._feed_sensor(block, result), block, result))
            self._run_collected(collect, {id(s): b for s, b, _ in fed})
        finally:
            self._collect = None
            collect.clear()
        if not self.defer_refinement:
            for sensor, _, result in fed:
                if sensor.to_refine or sensor.refined:
                    result.events += sensor.take_refined()
        return results

    def _prefilter(self, blocks: Sequence[Any]) -> None:
        """Band-pass the blocks that continue their sensor's stream in one piece, one
        ``sosfilt`` call per design and length (``BandPass.many``: row by row the numbers of a
        call per sensor); each sensor's feed then takes its row (``_Sensor.ready``)."""
        rows: dict[tuple[float, int], list[tuple[_Sensor, Any, np.ndarray]]] = {}
        for b in blocks:
            s = self._sensors.get(str(getattr(b, 'sensor_id', '') or ''))
            x = None if s is None else s.plain_samples(b)
            if s is not None and x is not None:
                assert s.fs is not None
                rows.setdefault((s.fs, x.size), []).append((s, b, x))
        for members in rows.values():
            lead = members[0][0]
            same = [m for m in members if m[0].cfg == lead.cfg]
            if len(same) < 2:
                continue
            y, states = BandPass.many([s.bandpass for s, _, _ in same], np.stack([x for _, _, x in same]))
            for (s, b, x), yi, zi in zip(same, y, states, strict=True):
                s.ready = (b, x, yi, zi)

    @staticmethod
    def _run_collected(collect: _Collector, block_of: dict[int, Any]) -> None:
        """The deferred frames of ``collect``: stacked per rate and settings, then each in turn."""
        pending = [s for s in collect.sensors if s.deferred is not None]
        while pending:
            lead = pending[0]
            assert lead.deferred is not None
            key = lead.deferred[1]
            group = [s for s in pending if s.deferred and s.deferred[1] == key and s.cfg == lead.cfg]
            pending = [s for s in pending if s not in group]
            arrays = None
            rows = [s.deferred[2] for s in group]  # type: ignore[index]
            if len(group) > 1 and rows == list(range(rows[0], rows[0] + len(rows))):
                raw, bpf = collect.rows(key, rows[0], len(rows))
                try:
                    arrays = lead.frame_arrays(raw, bpf, spanned=False)
                except (ValueError, TypeError, ArithmeticError):
                    arrays = None  # each alone below: the rejection goes to its own block
            for i, s in enumerate(group):
                assert s.deferred is not None
                first_frame, _, _, result = s.deferred
                try:
                    if arrays is None:
                        s.run_deferred()
                    else:
                        s.deferred = None
                        s.finish_frames(first_frame, arrays.row(i), result)
                except (ValueError, TypeError, ArithmeticError) as exc:
                    s.deferred = None
                    Analyzer._rejected(s, block_of[id(s)], result, exc)

    def refine_pending(self) -> list[Event]:
        """Events closed by earlier blocks, refined now (with ``defer_refinement``: the live
        node publishes a block's statuses first, then calls this)."""
        out: list[Event] = []
        for s in self._sensors.values():
            out += s.take_refined()
        return out

    def feed_many(self, blocks: Iterable[Any]) -> FeedResult:
        """Feed blocks in order; the concatenated results."""
        out = FeedResult()
        for b in blocks:
            out.extend(self.feed(b))
        return out

    def finish(self, reason: str = 'end_of_data') -> list[Event]:
        """Close open events (end of data, shutdown); returns them."""
        closed = self.refine_pending()
        for s in self._sensors.values():
            ev = s.finish(reason)
            if ev is not None:
                closed.append(ev)
        return closed

    def reset(self) -> list[Event]:
        """New record: close open events and forget every sensor; returns the closed events."""
        closed = self.finish('new_record')
        self._sensors.clear()
        return closed

    def summary(self) -> dict[str, Any]:
        """Run summary: per sensor events, zones, maxima, tracks, counters; plus config and modes."""
        ref = self.reference
        return {
            'config': {f.name: getattr(self.config, f.name) for f in fields(self.config)},
            'predicted_modes': [float(f) for f in self.modes],
            'reference': None if ref is None else {'kind': ref.kind, 'description': ref.description},
            'sensors': {sid: s.summary() for sid, s in self._sensors.items()},
        }


def build_modes(motor: str, propellant: str = '', *, n_modes: int = 6) -> tuple[np.ndarray, list[str]]:
    """Predicted axial modes (Hz) of ``motor`` (empty: none) and notes on what went wrong."""
    if not motor:
        return np.empty(0), []
    try:
        return predicted_axial_modes(motor, propellant or None, n_modes=n_modes), []
    except AnalysisReferenceError as exc:
        return np.empty(0), [f'no predicted axial modes: {exc}']


def build_reference(
    kind: str,
    *,
    motor: str = '',
    propellant: str = '',
    grain_temperature: float = float('nan'),
    reference_bag: str = '',
    reference_sensor: str = '',
    config: AnalysisConfig | None = None,
) -> tuple[PressureReference | None, list[str]]:
    """DC-shift reference of kind ``'model'``, ``'bag'`` or ``'none'``, and notes.

    A reference that cannot be built is reported in the notes and left out (no DC shift),
    except a bad ``kind``, which raises :class:`AnalysisConfigError`.
    """
    cfg = config or AnalysisConfig()
    if kind == 'none':
        return None, []
    if kind == 'model':
        if not motor or not np.isfinite(grain_temperature):
            return None, [
                'no model reference yet (motor and grain temperature unknown): DC shift not computed'
            ]
        try:
            p_eq = equilibrium_pressure(
                motor=motor, propellant=propellant or None, grain_temperature=grain_temperature
            )
        except AnalysisReferenceError as exc:
            return None, [f'no model reference: {exc}']
        return ModelReference(p_eq=p_eq, description=f'{motor} equilibrium at {grain_temperature:g} K'), []
    if kind == 'bag':
        if not reference_bag:
            raise AnalysisConfigError("reference 'bag' needs the reference_bag parameter")
        try:
            return ReferenceCurve.from_bag(
                reference_bag,
                sensor_id=reference_sensor,
                sigma=cfg.smoothing_sigma,
                ignition_pressure=cfg.ignition_pressure,
            ), []
        except AnalysisReferenceError as exc:
            return None, [f'no reference curve: {exc}']
    raise AnalysisConfigError(f"reference must be 'model', 'bag' or 'none', got {kind!r}")
