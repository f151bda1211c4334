"""``srm daq-sim BAG|SCENARIO ... --to tcp://127.0.0.1:PORT [--rate 1]``: a stand-in DAQ.

Streams a shipped firing (a bag: its SampleBlock channels and ``/stand/firing``) or a
synthetic scenario (generated on the fly) through the Python sender API
(:class:`srm_stand.daq.DaqSender`) at live pace (``--rate 1``; ``--rate 0`` as fast as the
receiver accepts, TCP back-pressure), one DATA frame per ``--frame`` seconds with every
channel, DAQ timestamps = the recorded acquisition times. Several sources are streamed
back to back in one session, ``--between`` seconds of quiet signal (the next firing's
initial level) apart, with continuous sample indices: a triggered session of several
firings.

Fault injection for tests and demos: ``--drop-frames 5,9`` counts those DATA frames but
does not send them (UDP loss), ``--reconnect-at 20`` drops the TCP connection before
frame 20 and reconnects with the same session (``--lose-on-reconnect N`` frames are lost
with the old connection). This module never imports rclpy.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from srm_stand.bag_io import Channel, FiringInfo
from srm_stand.daq.protocol import ChannelSpec
from srm_stand.daq.sender import DaqSender
from srm_stand.errors import DaqError, SrmStandError

__all__ = ['SimSource', 'load_source', 'main', 'stream']

_NS = 1_000_000_000


@dataclass
class SimSource:
    """What is streamed: channels (same length and rate) and what was fired."""

    name: str
    channels: list[Channel]
    firing: FiringInfo


def _root() -> Path:
    import os

    return Path(os.environ.get('SRM_ROOT') or Path(__file__).resolve().parents[4])


def load_source(name: str) -> SimSource:
    """A bag (path or name in bags/) or a synthetic scenario (shipped name or YAML path).

    Raises
    ------
    DaqError
        Neither a bag nor a scenario, or channels that cannot be streamed together.
    """
    from srm_stand.bag_io import read_channels, read_firing_info

    path = Path(name)
    bag = path if (path / 'metadata.yaml').is_file() else _root() / 'bags' / name
    try:
        if (bag / 'metadata.yaml').is_file():
            chans = list(read_channels(bag).values())
            firing = read_firing_info(bag) or FiringInfo(description=f'daq-sim of {bag.name}')
            src = SimSource(bag.name, chans, firing)
        else:
            from srm_stand.synthetic import generate, shipped_scenarios

            if not (path.suffix in ('.yaml', '.yml') and path.is_file()) and name not in shipped_scenarios():
                raise DaqError(
                    f'{name}: neither a bag (a path or a name in {_root() / "bags"}) nor a scenario '
                    f'({", ".join(shipped_scenarios())} or a YAML file)'
                )
            fir = generate(name)
            src = SimSource(fir.scenario.name, list(fir.channels), fir.firing)
    except SrmStandError as exc:
        if isinstance(exc, DaqError):
            raise
        raise DaqError(f'{name}: {exc}') from None
    rates = {c.sample_rate for c in src.channels}
    lengths = {len(c.samples) for c in src.channels}
    if len(rates) != 1 or len(lengths) != 1:
        raise DaqError(f'{name}: channels of different rates or lengths cannot be streamed as one frame')
    return src


def _specs(src: SimSource, dtype: str) -> list[ChannelSpec]:
    return [
        ChannelSpec(
            name=c.sensor_id,
            quantity=c.quantity,
            unit=c.unit,
            sample_rate=c.sample_rate,
            dtype=dtype,
            frame_id=c.frame_id,
        )
        for c in src.channels
    ]


def stream(
    sources: Sequence[SimSource],
    url: str,
    *,
    rate: float = 1.0,
    frame: float = 0.01,
    between: float = 1.0,
    dtype: str = 'float64',
    timestamps: bool = True,
    drop_frames: Sequence[int] = (),
    reconnect_at: int | None = None,
    lose_on_reconnect: int = 0,
    session_id: int | None = None,
    connect_timeout: float = 30.0,
    log: bool = False,
) -> dict[str, float]:
    """Stream ``sources`` back to back to ``url``; returns counters (frames, samples, wall_s, ...)."""
    if not (np.isfinite(rate) and 0 <= rate <= 1000):
        raise DaqError(f'--rate: {rate!r} is not in [0, 1000] (0 = as fast as possible)')
    if not 1e-4 <= frame <= 1.0:
        raise DaqError(f'--frame: {frame!r} s is not in [1e-4, 1]')
    first = sources[0]
    specs = _specs(first, dtype)
    for s in sources[1:]:
        if [(c.name, c.sample_rate) for c in _specs(s, dtype)] != [(c.name, c.sample_rate) for c in specs]:
            raise DaqError(
                f'{s.name}: other channels or rate than {first.name}; cannot stream in one session'
            )
    fs = specs[0].sample_rate
    # the whole session as one timeline: firing, quiet fill, firing, ...
    pieces: list[np.ndarray] = []
    for k, s in enumerate(sources):
        data = np.column_stack([c.samples for c in s.channels])
        if k:
            level = np.nanmedian(data[: min(100, len(data))], axis=0)
            pieces.append(np.tile(level, (round(between * fs), 1)))
        pieces.append(data)
    samples = np.concatenate(pieces) if len(pieces) > 1 else pieces[0]
    t0_ns = int(first.channels[0].t0_ns)
    desc = (
        first.firing.description
        if len(sources) == 1
        else (f'daq-sim: {len(sources)} firings back to back (' + ', '.join(s.name for s in sources) + ')')
    )
    f = first.firing
    tx = DaqSender(
        url,
        specs,
        session_id=session_id,
        stream='srm daq-sim',
        motor=f.motor,
        propellant=f.propellant,
        grain_temperature=f.grain_temperature,
        scenario=f.scenario,
        description=desc,
        definition_yaml=f.definition_yaml if len(sources) == 1 else '',
        t0_ns=t0_ns if timestamps else -(1 << 63),
        connect_timeout=connect_timeout,
    )
    n = max(1, round(frame * fs))
    drops = set(drop_frames)
    start = time.monotonic()
    frames = 0
    try:
        for k, lo in enumerate(range(0, len(samples), n)):
            hi = min(lo + n, len(samples))
            if rate > 0:
                delay = start + hi / fs / rate - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            if reconnect_at is not None and k == reconnect_at:
                tx.drop_connection()
                tx.connect()
            lost_here = reconnect_at is not None and reconnect_at <= k < reconnect_at + lose_on_reconnect
            t = t0_ns + round(lo * _NS / fs) if timestamps else None
            tx.send(samples[lo:hi], daq_time_ns=t, transmit=k not in drops and not lost_here)
            frames += 1
    finally:
        tx.close()
    wall = time.monotonic() - start
    out = {
        'frames': frames,
        'samples_per_channel': len(samples),
        'channels': len(specs),
        'bytes': tx.bytes_sent,
        'wall_s': wall,
        'dropped_frames': len(drops & set(range(frames))),
    }
    if log:
        print(
            f'daq-sim: {frames} frames, {len(samples)} samples x {len(specs)} channels to {url} in '
            f'{wall:.2f} s',
            file=sys.stderr,
        )
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """``srm daq-sim``; returns 0, or 1 with a one-line error."""
    p = argparse.ArgumentParser(prog='srm daq-sim', description=__doc__.split('\n\n')[0].split(': ', 1)[1])
    p.add_argument(
        'sources',
        nargs='+',
        metavar='BAG|SCENARIO',
        help='bag (path or name in bags/) or scenario (name or YAML); several = back to back',
    )
    p.add_argument('--to', required=True, metavar='URL', help='tcp://HOST:PORT or udp://HOST:PORT')
    p.add_argument(
        '--rate',
        type=float,
        default=1.0,
        help='1 live pace (default), 2 twice as fast, 0 as fast as the receiver accepts',
    )
    p.add_argument('--frame', type=float, default=0.01, help='seconds of data per DATA frame (default 0.01)')
    p.add_argument('--between', type=float, default=1.0, help='quiet seconds between back-to-back firings')
    p.add_argument(
        '--dtype',
        choices=('float32', 'float64'),
        default='float64',
        help='wire type (default float64: the recorded values exactly)',
    )
    p.add_argument('--no-timestamps', action='store_true', help='send no DAQ time (the receiver stamps)')
    p.add_argument('--drop-frames', default='', metavar='K,K,...', help='DATA frames counted but not sent')
    p.add_argument(
        '--reconnect-at', type=int, metavar='K', help='TCP: reconnect (same session) before frame K'
    )
    p.add_argument(
        '--lose-on-reconnect',
        type=int,
        default=0,
        metavar='N',
        help='frames lost with the old connection at --reconnect-at',
    )
    p.add_argument('--connect-timeout', type=float, default=30.0, help='keep trying to connect this long, s')
    args = p.parse_args(list(sys.argv[1:] if argv is None else argv))
    try:
        drops = [int(x) for x in args.drop_frames.split(',') if x.strip()]
    except ValueError:
        p.exit(2, f'srm daq-sim: error: --drop-frames: {args.drop_frames!r} is not a list of integers\n')
    try:
        sources = [load_source(s) for s in args.sources]
        stream(
            sources,
            args.to,
            rate=args.rate,
            frame=args.frame,
            between=args.between,
            dtype=args.dtype,
            timestamps=not args.no_timestamps,
            drop_frames=drops,
            reconnect_at=args.reconnect_at,
            lose_on_reconnect=args.lose_on_reconnect,
            connect_timeout=args.connect_timeout,
            log=True,
        )
    except DaqError as exc:
        print(f'srm daq-sim: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == '__main__':
    sys.exit(main())
