"""Benchmark of the twin's quasi-static planar solve (prints figures; no timed assertions).

    .venv/bin/python benchmarks/bench_twin.py [--steps 1200] [--baseline 40]

Sweeps the tendon of a 60 mm robot at 20 kPa up and down in 0.01 mm steps (the quasi-static use:
each solve warm-started from the previous one, friction memory on), and times

- the static solve (CasADi SX Function: unrolled RK4 shooting + Newton, ``Twin.solve_rod``),
- the whole ``Twin.pose`` (solve plus droop, overhang, CC fit and state assembly),
- the same rod solved by scipy ``solve_ivp`` (DOP853) + ``root``
  (:func:`mammobot_oc.twin.reference.solve_reference`, warm-started too) on a subset: the baseline.

Target (issue 3): at most 1 ms median for the static solve on this 2-core machine.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from mammobot_oc.twin import Twin, load_twin_params
from mammobot_oc.twin.kinematics import base_rotation
from mammobot_oc.twin.reference import solve_reference


def stats(seconds):
    ms = np.asarray(seconds) * 1e3
    return float(np.median(ms)), float(np.percentile(ms, 95))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1200, help="warm-started solves (>= 1000)")
    parser.add_argument("--baseline", type=int, default=40, help="scipy solves (slow)")
    args = parser.parse_args(argv)

    params = load_twin_params()
    twin = Twin(params)
    t0 = time.perf_counter()
    twin.reset()                                     # builds the CasADi Function once
    build = time.perf_counter() - t0
    L, P = 0.06, 20e3
    ramp = np.arange(0.0, 5e-3 + 1e-12, 1e-5)
    path = np.concatenate([ramp, ramp[::-1]])
    disp = np.resize(path, args.steps)
    m = params.mount
    R = base_rotation(m.base_tilt, m.base_tilt_azimuth, m.base_roll)
    g_local = R.T @ m.gravity

    solve_t, pose_t, rounds, vectors = [], [], [], []
    for i, d in enumerate(disp):
        p = twin.rod_vector(L, L, 0.0, d, P, g_local)
        t0 = time.perf_counter()
        sol = twin.solve_rod(p, L)
        solve_t.append(time.perf_counter() - t0)
        rounds.append(sol.rounds)
        t0 = time.perf_counter()
        twin.pose(L, d, P)                           # stores memory and warm start
        pose_t.append(time.perf_counter() - t0)
        vectors.append(p)

    pick = np.linspace(0, len(vectors) - 1, args.baseline).astype(int)
    base_t, z = [], (0.0, 1.0)
    for k in pick:
        t0 = time.perf_counter()
        ref = solve_reference(vectors[k], z0=z)
        base_t.append(time.perf_counter() - t0)
        z = (ref.base_moment, ref.tension)

    s_med, s_p95 = stats(solve_t)
    p_med, p_p95 = stats(pose_t)
    b_med, b_p95 = stats(base_t)
    print(f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}")
    print(f"CasADi Function build (once): {build:.2f} s; grid {3 * params.numerics.steps_per_segment} "
          f"RK4 steps; Newton rounds per solve: median {np.median(rounds):.0f}, max {max(rounds)}")
    print(f"{'what':44s} {'n':>5s} {'median ms':>10s} {'p95 ms':>8s}")
    print(f"{'static solve, warm-started (CasADi SX)':44s} {len(solve_t):5d} {s_med:10.3f} {s_p95:8.3f}")
    print(f"{'Twin.pose (solve + assembly)':44s} {len(pose_t):5d} {p_med:10.3f} {p_p95:8.3f}")
    print(f"{'baseline: scipy solve_ivp(DOP853) + root':44s} {len(base_t):5d} {b_med:10.3f} {b_p95:8.3f}")
    print(f"speed-up of the static solve over the baseline (median): {b_med / s_med:.0f}x")
    print(f"target <= 1 ms median: {'met' if s_med <= 1.0 else 'NOT met'} ({s_med:.3f} ms)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
