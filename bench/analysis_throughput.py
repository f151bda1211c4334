"""Offline analysis throughput (one core) vs scipy.signal.ShortTimeFFT, and memory vs record length.

Run: ``python bench/analysis_throughput.py`` (in the env). Writes the ``analysis_throughput``
section of docs/benchmarks.md.

* Throughput: the full :class:`srm_analysis.pipeline.Analyzer` (band-pass, STFT/PSD,
  dominant mode, kernel mean, p2p/RMS, verdict, events and their refinement from the
  envelope), fed 3.28 s blocks as ``srm analyze`` does, on synthetic records at 20 kHz and
  100 kHz (the same physical signal: settings are durations); CPU time of this process with
  BLAS/FFT threads pinned to one. In the same run ``ShortTimeFFT.spectrogram`` (same window,
  hop and linear detrend, frames inside the signal) on the same samples, and the CPU time of
  the event refinement alone (:meth:`_Sensor.refine`, per event).
* Memory: peak traced allocation (tracemalloc) and peak RSS of a child process that streams
  records of two lengths through the analyzer, generating the samples block by block.
"""

from __future__ import annotations

import os

for _var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ[_var] = '1'  # "one core": no BLAS helper threads

import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import scipy.signal  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_line, update_section  # noqa: E402

from srm_analysis.modes import mode_bins  # noqa: E402
from srm_analysis.pipeline import AnalysisConfig, Analyzer  # noqa: E402
from srm_analysis.smoothing import ModelReference  # noqa: E402
from srm_analysis.spectra import FrameBuffer, StreamingSTFT  # noqa: E402

FS = 20000.0


class _Blk:
    __slots__ = ('first_index', 'sample_rate', 'samples', 'sensor_id', 'stamp_ns')

    def __init__(self, first: int, x: np.ndarray, fs: float = FS) -> None:
        self.sensor_id, self.sample_rate, self.first_index = 'p_head', fs, first
        self.stamp_ns, self.samples = round(first * 1e9 / fs), x


def record_chunks(seconds: float, *, chunk: float = 1.0, seed: int = 1, fs: float = FS):
    """A synthetic record generated block by block: plateau 10 MPa, noise, and every 20 s a
    0.6 s 260 Hz zone (growth 150 /s to 4 % p2p/mean, decay 80 /s), as in a firing."""
    rng = np.random.default_rng(seed)
    n_chunk = round(chunk * fs)
    total = round(seconds * fs)
    for start in range(0, total, n_chunk):
        n = min(n_chunk, total - start)
        t = (start + np.arange(n)) / fs
        x = 1e7 * np.clip(t / 0.05, 0, 1) + 2e4 * rng.standard_normal(n)
        tau = t % 20.0 - 12.0
        env = 0.04 / (1 + 19 * np.exp(-150 * np.clip(tau, 0, 0.6))) * np.exp(-80 * np.maximum(tau - 0.6, 0))
        x += np.where(tau >= 0, 0.5 * env * 1e7 * np.sin(2 * np.pi * 260.0 * t), 0.0)
        yield start, x


def throughput(seconds: float = 500.0, repeats: int = 5, fs: float = FS) -> dict[str, float]:
    data = [(s, x) for s, x in record_chunks(seconds, chunk=3.2768, fs=fs)]  # as srm analyze merges
    x_all = np.concatenate([x for _, x in data])
    n = x_all.size
    cfg, _ = AnalysisConfig().for_rate(fs)
    best = {
        'analyzer': np.inf,
        'stft_only': np.inf,
        'band_only': np.inf,
        'scipy': np.inf,
        'scipy_nodetrend': np.inf,
    }
    # per block, the least CPU time over the repeats (summed: 'analyzer_blocks'): a run
    # interrupted by another process's burst on a shared machine costs only that block
    per_block = np.full(len(data) + 1, np.inf)
    events = 0
    refine: list[float] = []
    from srm_analysis import pipeline

    original = pipeline._Sensor.refine

    def timed(self, ev):  # the refinement's own CPU time, per event
        t = time.process_time()
        original(self, ev)
        refine.append(time.process_time() - t)

    for _ in range(repeats):
        an = Analyzer(
            AnalysisConfig(), reference=ModelReference(p_eq=1e7), modes=[260.0], keep_statuses=False
        )
        refine.clear()
        pipeline._Sensor.refine = timed
        t0 = time.process_time()
        for j, (s, x) in enumerate(data):
            tb = time.process_time()
            an.feed(_Blk(s, x, fs))
            per_block[j] = min(per_block[j], time.process_time() - tb)
        tb = time.process_time()
        an.finish()
        per_block[-1] = min(per_block[-1], time.process_time() - tb)
        best['analyzer'] = min(best['analyzer'], time.process_time() - t0)
        pipeline._Sensor.refine = original
        events = len(an.summary()['sensors']['p_head']['events'])
        stft = StreamingSTFT(cfg.stft(), fs)
        buf = FrameBuffer(cfg.window_length, cfg.hop)
        t0 = time.process_time()
        for _, x in data:
            for _, view in buf.push(x[None, :]):
                stft.psd(view[0])
        best['stft_only'] = min(best['stft_only'], time.process_time() - t0)
        band = mode_bins(
            stft.nbins,
            bin_spacing=stft.bin_spacing,
            band=(cfg.band_low, cfg.band_high),
            lobe_bins=cfg.lobe_bins,
        )
        buf = FrameBuffer(cfg.window_length, cfg.hop)
        t0 = time.process_time()
        for _, x in data:
            for _, view in buf.push(x[None, :]):
                stft.psd_bins(view[0], band)
        best['band_only'] = min(best['band_only'], time.process_time() - t0)
        sft = scipy.signal.ShortTimeFFT.from_window(
            'hann', fs, cfg.window_length, cfg.window_length - cfg.hop, fft_mode='onesided2X', scale_to='psd'
        )
        p1 = (n - cfg.window_length) // cfg.hop + 1
        t0 = time.process_time()
        sft.spectrogram(x_all, detr='linear', p0=0, p1=p1, k_offset=cfg.window_length // 2)
        best['scipy'] = min(best['scipy'], time.process_time() - t0)
        t0 = time.process_time()
        sft.spectrogram(x_all, p0=0, p1=p1, k_offset=cfg.window_length // 2)
        best['scipy_nodetrend'] = min(best['scipy_nodetrend'], time.process_time() - t0)
    best['analyzer_blocks'] = float(per_block.sum())
    return {
        'fs': fs,
        'samples': n,
        'events': events,
        'refine_per_event': float(np.median(refine)) if refine else float('nan'),
        **{k: v for k, v in best.items()},
        **{f'{k}_rate': n / v for k, v in best.items()},
    }


def memory_child(seconds: float) -> None:
    """Child mode: stream ``seconds`` of record through the analyzer; print peak memory as JSON."""
    an = Analyzer(AnalysisConfig(), reference=ModelReference(p_eq=1e7), modes=[260.0], keep_statuses=False)
    gen = record_chunks(seconds, chunk=0.01)  # 10 ms blocks, as live
    tracemalloc.start()
    for s, x in gen:
        an.feed(_Blk(s, x))
    an.finish()
    an.summary()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    # VmHWM: this process's own peak RSS (ru_maxrss would carry the parent's over exec)
    rss = 0
    for line in Path('/proc/self/status').read_text().splitlines():
        if line.startswith('VmHWM:'):
            rss = int(line.split()[1]) * 1024
    print(json.dumps({'seconds': seconds, 'traced_peak': peak, 'max_rss': rss}))


def memory(lengths: tuple[float, float] = (60.0, 600.0)) -> list[dict[str, float]]:
    out = []
    for sec in lengths:
        r = subprocess.run(
            [sys.executable, __file__, '--memory-child', str(sec)], capture_output=True, text=True, check=True
        )
        out.append(json.loads(r.stdout.strip().splitlines()[-1]))
    return out


def main() -> int:
    seconds = float(os.environ.get('BENCH_SECONDS', '500'))
    load0 = os.getloadavg()[0]
    rates = [throughput(seconds, fs=FS), throughput(seconds / 5, fs=100_000.0)]
    load1 = os.getloadavg()[0]
    shared = ' (shared machine: CPU times inflated)' if max(load0, load1) > 1.5 else ''
    mem = memory()
    body = [
        '## Offline analysis throughput (`bench/analysis_throughput.py`)',
        '',
        machine_line(),
        'Command: `python bench/analysis_throughput.py` (BLAS threads pinned to 1; CPU time of this process; '
        'best of 5 runs, and the sum over the blocks of each block\'s best of the 5, which a shared '
        'machine disturbs less).',
        f'Load average (1 min) at the start / end of the throughput runs: {load0:.1f} / {load1:.1f} on '
        f'{os.cpu_count()} cores{shared}.',
        '',
        f'Records: {rates[0]["samples"] / 1e6:.1f} M samples at 20 kHz and {rates[1]["samples"] / 1e6:.1f} M '
        'at 100 kHz of the same physical signal (10 MPa plateau, noise, a 0.6 s 260 Hz zone every 20 s), fed '
        'as 3.28 s blocks (as `srm analyze` merges blocks); defaults (window 0.2048 s, hop 0.0512 s, Hann, '
        'linear detrend: 4096/1024 samples at 20 kHz, 20480/5120 at 100 kHz).',
        '',
        '| rate | what | CPU time, s | throughput, M samples/s |',
        '|---|---|---|---|',
    ]
    for tp in rates:
        khz = f'{tp["fs"] / 1e3:g} kHz'
        body += [
            f'| {khz} | full `Analyzer` (band-pass, STFT/PSD, mode, mean, p2p/RMS, verdict, events '
            'refined) | '
            f'{tp["analyzer"]:.3f} | {tp["analyzer_rate"] / 1e6:.1f} |',
            f'| {khz} | the same, sum of each block\'s best CPU time | '
            f'{tp["analyzer_blocks"]:.3f} | {tp["analyzer_blocks_rate"] / 1e6:.1f} |',
            f'| {khz} | streaming STFT/PSD alone, all bins as the live node (`FrameBuffer` + '
            '`StreamingSTFT.psd`) | '
            f'{tp["stft_only"]:.3f} | '
            f'{tp["stft_only_rate"] / 1e6:.1f} |',
            f'| {khz} | band-limited PSD alone, as the offline analyzer forms it (`StreamingSTFT.psd_bins`, '
            f'mode band) | {tp["band_only"]:.3f} | {tp["band_only_rate"] / 1e6:.1f} |',
            f'| {khz} | `scipy.signal.ShortTimeFFT.spectrogram` (same frames, linear detrend) | '
            f'{tp["scipy"]:.3f} | {tp["scipy_rate"] / 1e6:.1f} |',
        ]
    body.append('')
    for tp in rates:
        ok_rate = tp['analyzer_rate'] >= 20e6
        body.append(
            f'- {tp["fs"] / 1e3:g} kHz: target >= 20 M samples/s **{"met" if ok_rate else "NOT met"}** '
            f'({tp["analyzer_rate"] / 1e6:.1f} M/s whole runs, '
            f'{tp["analyzer_blocks_rate"] / 1e6:.1f} M/s from each block\'s best); '
            'full analyzer / ShortTimeFFT time '
            f'{tp["analyzer"] / tp["scipy"]:.2f}x; {tp["events"]} events, refinement (envelope edges, rates) '
            f'{tp["refine_per_event"] * 1e3:.1f} ms CPU per event.'
        )
    body += [
        '',
        'Memory while streaming 10 ms blocks (child process per length):',
        '',
        '| record length, s | samples | peak traced allocation, MiB | peak RSS, MiB |',
        '|---|---|---|---|',
    ]
    for m in mem:
        body.append(
            f'| {m["seconds"]:.0f} | {m["seconds"] * FS / 1e6:.1f} M | {m["traced_peak"] / 2**20:.2f} | '
            f'{m["max_rss"] / 2**20:.1f} |'
        )
    body.append('')
    body.append(
        '(20 kHz; the history kept to refine an event at its close is a fixed 6 s ring buffer, '
        'event_history.)'
    )
    grow = mem[1]['traced_peak'] / mem[0]['traced_peak']
    body += [
        '',
        f'Traced peak at {mem[1]["seconds"]:.0f} s / at {mem[0]["seconds"]:.0f} s: {grow:.2f}x '
        '(bounded buffers: independent of record length).',
    ]
    text = '\n'.join(body)
    update_section('analysis_throughput', text)
    print(text)
    return 0


if __name__ == '__main__':
    if len(sys.argv) == 3 and sys.argv[1] == '--memory-child':
        memory_child(float(sys.argv[2]))
        sys.exit(0)
    sys.exit(main())
