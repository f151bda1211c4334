"""Benchmark of srm_flight's dispersion: trajectories per second beside one deterministic flight.

Target (issue 13): 1000 trajectories of the Monte Carlo dispersion (every input spread as
the rocket file says, shipped nominal firing, 45 deg) in under 10 s wall on this 2-core
machine. Also: one deterministic trajectory (``simulate``, the batch core's float loop,
with and without the critical-period probe) and the array loop alone at n = 1000 without
spread (the per-step cost of the core).

Run: ``python bench/dispersion.py`` in the env (``source tools/env.sh``).
"""

from __future__ import annotations

import os
import resource
import statistics
import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import machine_line, update_section

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = ROOT / 'bags' / 'sprm01_288K_nominal'


def main() -> int:
    from srm_flight.batch import BatchFlight, BatchThrust, SampleInputs
    from srm_flight.dispersion import load_spec, run_dispersion
    from srm_flight.rocket import load_rocket
    from srm_flight.thrust import load_thrust, synthetic_thrust
    from srm_flight.trajectory import simulate

    rocket = load_rocket()
    if NOMINAL.is_dir():
        curve, name = load_thrust(NOMINAL), str(NOMINAL.relative_to(ROOT))
    else:
        curve, name = synthetic_thrust(F_mean=42000.0), 'synthetic 42 kN, 1 s'
    spec = load_spec(rocket)
    load0 = os.getloadavg()[0]
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        simulate(rocket, curve, elevation_deg=45.0)  # warm-up
        det = {}
        for probe in (False, True):
            wall, cpu = [], []
            for _ in range(5):
                t0, c0 = time.perf_counter(), time.process_time()
                r = simulate(rocket, curve, elevation_deg=45.0, probe=probe)
                wall.append(time.perf_counter() - t0)
                cpu.append(time.process_time() - c0)
            det[probe] = (statistics.median(wall), statistics.median(cpu), r.summary.range)
        # the array loop, 1000 identical samples (no spread): per-step cost of the core
        inp = SampleInputs.nominal(rocket, 1000, elevation_deg=45.0)
        b = BatchFlight(rocket, BatchThrust(curve.t, curve.F, burnout=curve.burnout_time), inp)
        b.declare_burnout(curve.burnout_time)
        t0, c0 = time.perf_counter(), time.process_time()
        o = b.run()
        array_wall, array_cpu = time.perf_counter() - t0, time.process_time() - c0
        array_steps = int(o.steps.max())
        runs = {}
        for workers in (2, 1):
            t0 = time.perf_counter()
            c0 = time.process_time()
            k0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            d = run_dispersion(
                rocket, curve, elevation_deg=45.0, n=1000, seed=1, spec=spec, T_meas=288.0, workers=workers
            )
            wall = time.perf_counter() - t0
            k1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = time.process_time() - c0 + (k1.ru_utime + k1.ru_stime) - (k0.ru_utime + k0.ru_stime)
            runs[workers] = (wall, cpu, d.summary(bootstrap=200), int(d.outcome.steps.max()))
    load1 = os.getloadavg()[0]
    wall2, cpu2, s2, steps2 = runs[2]
    ok = wall2 < 10.0
    # on a loaded machine the wall time says little: the CPU of both workers, halved, is what
    # an idle 2-core machine would take (plus ~0.3 s of worker start-up)
    idle_estimate = cpu2 / 2.0 + 0.3
    body = '\n'.join(
        [
            '## srm_flight: dispersion (Monte Carlo) throughput',
            '',
            'Command: `source tools/env.sh && python bench/dispersion.py`',
            '',
            f'{machine_line()} Load average {load0:.1f} at the start, {load1:.1f} at the end (2 cores shared '
            'by seven engineers during the run: wall times are inflated by contention).',
            '',
            f'Thrust `{name}`, rocket R-127, elevation 45 deg; one integrator core (`srm_flight.batch`, '
            'Dormand-Prince 5(4), per-sample steps, steps on the thrust samples while burning).',
            '',
            '| what | wall | CPU | trajectories / s | note |',
            '|---|---|---|---|---|',
            f'| one deterministic flight (`simulate`, float loop, no probe) | {1e3 * det[False][0]:.0f} ms | '
            f'{1e3 * det[False][1]:.0f} ms | {1 / det[False][0]:.1f} | '
            f'range {det[False][2]:.1f} m, median of 5 |',
            f'| the same with the critical-period probe (`srm fly`) | {1e3 * det[True][0]:.0f} ms | '
            f'{1e3 * det[True][1]:.0f} ms | {1 / det[True][0]:.1f} | 2 flights, the probe for 10 s |',
            f'| array loop, 1000 identical samples, no spread | {array_wall:.1f} s | {array_cpu:.1f} s | '
            f'{1000 / array_wall:.0f} | '
            f'{array_steps} steps |',
            f'| **dispersion n = 1000, every spread, 2 workers** | **{wall2:.1f} s** | {runs[2][1]:.1f} s | '
            f'**{1000 / wall2:.0f}** | '
            f'{steps2} steps (gusts keep the incidence oscillating); target < 10 s: '
            f'{"ok" if ok else "MISSED"} (idle 2-core estimate from the CPU: {idle_estimate:.1f} s) |',
            f'| dispersion n = 1000, every spread, 1 worker | {runs[1][0]:.1f} s | {runs[1][1]:.1f} s | '
            f'{1000 / runs[1][0]:.0f} | '
            f'{runs[1][3]} steps |',
            '',
            f'Dispersion result (seed 1): range mean {s2["range_m"]["mean"]:.0f} m, sigma '
            f'{s2["range_m"]["sigma"]:.0f} m, 99.73 % interval [{s2["safety_interval"]["low"]:.0f}, '
            f'{s2["safety_interval"]["high"]:.0f}] m; {100 * s2["fraction_unstable"]:.1f} % unstable, '
            f'{100 * s2["fraction_not_completed"]:.1f} % not completed. The walls include process start-up '
            'of the two worker processes (fork) and the thrust rows at each sampled grain temperature. '
            'No independent 6-DOF simulator was run here (the issue quotes ~1 % agreement with one).',
        ]
    )
    update_section('dispersion', body)
    print(body)
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
