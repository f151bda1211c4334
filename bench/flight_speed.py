"""Benchmark of srm_flight: offline trajectory CPU time and live node CPU load at 1 kHz thrust.

Targets (issue 5): a full trajectory (burn + ballistic flight to impact, ~60 s of flight)
in under 0.2 s CPU; the flight node following 1 kHz /stand/thrust using under 10 % of one
core (node process CPU time, publisher in this other process).

Run: ``python bench/flight_speed.py`` in the env (``source tools/env.sh``).
"""

from __future__ import annotations

import math
import os
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))

from _report import cpu_speed_ms, machine_line, update_section

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = ROOT / 'bags' / 'sprm01_288K_nominal'


def _curve():
    from srm_flight.thrust import load_thrust, synthetic_thrust

    if NOMINAL.is_dir():
        return load_thrust(NOMINAL), str(NOMINAL.relative_to(ROOT))
    return synthetic_thrust(F_mean=42000.0), 'synthetic 42 kN, 1 s'


def bench_offline(repeats: int = 7) -> dict:
    from srm_flight.rocket import load_rocket
    from srm_flight.trajectory import simulate

    rocket = load_rocket()
    curve, name = _curve()
    out = {'source': name}
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        simulate(rocket, curve, elevation_deg=45.0)  # warm-up (imports, caches)
        for el in (45.0, 20.0):
            cpu = []
            for _ in range(repeats):
                t0 = time.process_time()
                r = simulate(rocket, curve, elevation_deg=el)
                cpu.append(time.process_time() - t0)
            out[el] = (statistics.median(cpu), max(cpu), r.summary.flight_time, r.summary.range)
    return out


def _cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def bench_node(repeats: int = 4) -> dict:
    import numpy as np
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from ros_util import start_node

    from srm_interfaces.msg import FiringInfo, FlightSummary

    os.environ.setdefault('ROS_DOMAIN_ID', '77')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    curve, name = _curve()
    t_idx = np.arange(0.0, curve.t[-1] + 0.3, 1e-3)
    F = np.interp(t_idx, curve.t, curve.F, right=0.0)
    log_dir = Path(tempfile.mkdtemp(prefix='flight_bench_'))
    proc = start_node('srm_flight.flight_node', log_dir=log_dir)  # default params (25 Hz state)
    rclpy.init()
    node = rclpy.create_node('flight_bench_feeder')
    summaries: list = []
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    latched = QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
    )
    pub = node.create_publisher(WrenchStamped, '/stand/thrust', reliable)
    pub_firing = node.create_publisher(FiringInfo, '/stand/firing', latched)
    node.create_subscription(FlightSummary, '/flight/summary', summaries.append, latched)
    end = time.monotonic() + 30
    while pub.get_subscription_count() == 0 and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(1.0)  # node start-up CPU settles
    cpu0, wall0 = _cpu_seconds(proc.proc.pid), time.monotonic()
    burn_cpu = 0.0
    burn_wall = 0.0
    # 'following' window: ignition .. 50 ms before burnout (excludes the completion to impact)
    k_split = int(np.searchsorted(t_idx, curve.burnout_time - 0.05))
    t_base = 1_700_000_000 * 10**9
    sent = 0
    for rep in range(repeats):
        pub_firing.publish(FiringInfo(motor='sprm01', scenario=f'bench-{rep}'))
        time.sleep(0.05)
        c_b, w_b = _cpu_seconds(proc.proc.pid), time.monotonic()
        start = time.monotonic()
        for k0 in range(0, len(t_idx), 10):  # 10 messages every 10 ms: 1 kHz
            if k0 == (k_split // 10) * 10:
                burn_cpu += _cpu_seconds(proc.proc.pid) - c_b
                burn_wall += time.monotonic() - w_b
            for k in range(k0, min(k0 + 10, len(t_idx))):
                msg = WrenchStamped()
                ns = t_base + round((rep * 10.0 + t_idx[k]) * 1e9)
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 10**9)
                msg.wrench.force.x = float(F[k])
                pub.publish(msg)
                sent += 1
            rclpy.spin_once(node, timeout_sec=0.0)
            delay = start + (k0 + 10) * 1e-3 - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        end = time.monotonic() + 5.0
        n0 = len(summaries)
        while len(summaries) == n0 and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
    cpu1, wall1 = _cpu_seconds(proc.proc.pid), time.monotonic()
    node.destroy_node()
    rclpy.try_shutdown()
    proc.stop()
    return {
        'source': name,
        'messages': sent,
        'flights': len(summaries),
        'burn_load': burn_cpu / burn_wall,
        'total_load': (cpu1 - cpu0) / (wall1 - wall0),
        'wall': wall1 - wall0,
        'range': summaries[-1].range if summaries else math.nan,
    }


def main() -> int:
    speed = cpu_speed_ms()
    off = bench_offline()
    nd = bench_node()
    speed_after = cpu_speed_ms()
    ok_off = all(off[el][0] < 0.2 for el in (45.0, 20.0))
    load = os.getloadavg()[0]
    ok_node = nd['burn_load'] < 0.10
    lines = [
        '## srm_flight: trajectory and flight node',
        '',
        'Command: `source tools/env.sh && python bench/flight_speed.py`',
        '',
        f'{machine_line()} Load average at the end: {load:.1f} (on this VM the CPU time of the same '
        'work varies by up to 1.7x over a day). Speed of the machine (`bench/_report.py` `cpu_speed_ms`, '
        f'lower is faster; 46-230 ms seen on this VM): {speed:.0f} ms before, {speed_after:.0f} ms after.',
        '',
        f'Offline trajectory (`simulate`: the batch core\'s float loop, DP5 rtol 1e-5, steps on every '
        f'thrust sample while burning, plus the critical-period probe), thrust `{off["source"]}`, CPU time '
        'per full flight (rail + burn + ballistic to impact), median of 7 (max):',
        '',
        '| elevation | CPU median | CPU max | time of flight | range | target |',
        '|---|---|---|---|---|---|',
    ]
    for el in (45.0, 20.0):
        med, mx, tf, rng = off[el]
        lines.append(
            f'| {el:g} deg | {med * 1e3:.0f} ms | {mx * 1e3:.0f} ms | {tf:.1f} s | {rng:.0f} m | '
            f'< 200 ms {"ok" if med < 0.2 else "MISSED"} |'
        )
    lines += [
        '',
        f'Flight node (`srm_flight.flight_node`, separate process) fed `{nd["source"]}` thrust on '
        f'`/stand/thrust` at 1 kHz (10 messages every 10 ms) by this script, {nd["flights"]} firings, '
        f'{nd["messages"]} messages, node CPU from /proc over {nd["wall"]:.1f} s:',
        '',
        f'- following the thrust (ignition to 50 ms before burnout, /flight/state at 25 Hz, '
        f'`live_rtol` 1e-4): '
        f'**{100 * nd["burn_load"]:.1f} %** of one core (target < 10 %: {"ok" if ok_node else "MISSED"})',
        f'- whole run, including the ballistic completion to impact at each burnout (a one-off burst '
        f'of about one offline trajectory) and the idle time between firings: '
        f'**{100 * nd["total_load"]:.1f} %** of one core',
        f'- last range published: {nd["range"]:.0f} m',
    ]
    update_section('flight_speed', '\n'.join(lines))
    print('\n'.join(lines))
    return 0 if ok_off and ok_node else 1


if __name__ == '__main__':
    sys.exit(main())
