"""Benchmark: every model's fit on the shipped dataset against scipy with finite differences.

    python benchmarks/bench_identification.py [--data FILE.csv] [--repeats 20]

For each model with free parameters, from the same start (the best screened multi-start candidate)
and to the same optimum, it times

- ours: the projected Levenberg-Marquardt loop on the CasADi Functions (AD Jacobian, Gauss-Newton
  Hessian) that ``fit_model`` uses, as compiled chunks of iterations (``fused.py``),
- baseline A: ``scipy.optimize.least_squares`` (trf, bounds) with a 2-point finite-difference
  Jacobian on the *same* CasADi residual Function (only the Jacobian differs),
- baseline B: the same scipy call on residuals written with the numeric layer
  (``Model.curvature``), as a user would write them without the residual Functions,
- baseline C: as A, but with the residual Function compiled to C like ours (so that only the
  Jacobian and the solver differ, not the evaluation engine),

checks that the optima agree to 1e-6 relative (and which has the lower cost), and prints median/p95
times and the ratios. It also
times the full default fit of all models (``fit_model`` with multi-start, without the k-fold
cross-validation) and the full study (with it). Speed goals: all fits under 1 s in total, ours at
least 10x faster than baseline A.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np
from scipy.optimize import least_squares

from mammobot_oc.identification import (FitOptions, fit_model, least_squares_problem,
                                        load_curvature_dataset, run_table2, StudyConfig)
from mammobot_oc.identification.fitter import (_bounds_and_reference, _data_matrix,
                                               _levenberg_marquardt, _registered_model)
from mammobot_oc.identification.compiled import compile_function, compiler
from mammobot_oc.identification.study import default_dataset_path

JOBS = (("K1", None), ("K2", None), ("K2+r_o", ("r_o",)), ("M1", None), ("M2", None),
        ("M3", None), ("MC", None))


def _times(fn, repeats):
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        value = fn()
        out.append(time.perf_counter() - t0)
    return value, out


def _fmt(ts):
    ts = sorted(ts)
    p95 = ts[min(len(ts) - 1, int(round(0.95 * (len(ts) - 1))))]
    return statistics.median(ts), p95


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", help="dataset CSV (default: the shipped dataset)")
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args(argv)
    path = Path(args.data) if args.data else default_dataset_path()
    ds = load_curvature_dataset(path)
    options = FitOptions(cv_folds=0)
    print(f"dataset {path} ({len(ds)} points); {args.repeats} repeats; times in ms")
    print(f"compiled C for ours: {compiler() is not None}")
    print(f"{'model':<8} {'ours med':>9} {'p95':>7} {'A med':>8} {'p95':>7} {'B med':>8} "
          f"{'C med':>8} {'A/ours':>7} {'B/ours':>7} {'C/ours':>7} {'max rel diff':>12} "
          f"{'cost gap':>10}  evals ours/A")
    ratios, ratios_c, cost_gaps, worst = [], [], [], 0.0
    for label, free in JOBS:
        name = label.split("+")[0]
        model = _registered_model(name, ds.robot, free)
        if not model.free:
            continue
        problem = least_squares_problem(model, len(ds), options.residual)
        data = ca.DM(_data_matrix(problem, ds))   # converted once, for ours and for A alike
        w = ca.DM.ones(1, len(ds))
        fast_residual = compile_function(problem.residual_mx)
        p_ref, lo, hi, slo, shi = _bounds_and_reference(model, options)
        # the same start for all three: the best screened multi-start candidate
        rng = np.random.default_rng(options.seed)
        cand = slo[:, None] + (shi - slo)[:, None] * rng.random((p_ref.size, options.candidates))
        costs = np.asarray(problem.cost_batch(options.candidates)(cand, p_ref, data, w)).ravel()
        z0 = cand[:, int(np.nanargmin(np.where(np.isfinite(costs), costs, np.nan)))]

        ours, t_ours = _times(lambda: _levenberg_marquardt(problem, z0, p_ref, data, w, lo, hi,
                                                           options), args.repeats)

        def residual_a(z):
            return np.asarray(problem.residual_only(z, p_ref, data, w)).ravel()

        def residual_c(z):
            return np.asarray(fast_residual(z, p_ref, data, w)).ravel()

        l, l_t0, P, kappa = ds.l, ds.l_t0, ds.P, ds.kappa
        delta_s = ds.delta_s if model.has_delta_s else 0.0

        def residual_b(z):
            return model.curvature(l, l_t0, P, delta_s, params=p_ref * np.exp(z)) - kappa

        tol = dict(xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000)
        sol_a, t_a = _times(lambda: least_squares(residual_a, z0, jac="2-point", bounds=(lo, hi),
                                                  **tol), args.repeats)
        sol_c, t_c = _times(lambda: least_squares(residual_c, z0, jac="2-point", bounds=(lo, hi),
                                                  **tol), args.repeats)
        sol_b, t_b = _times(lambda: least_squares(residual_b, z0, jac="2-point", bounds=(lo, hi),
                                                  **tol), max(3, args.repeats // 5))
        p_ours = p_ref * np.exp(ours.z)
        diff = max(float(np.max(np.abs(p_ref * np.exp(sol.x) / p_ours - 1)))
                   for sol in (sol_a, sol_b, sol_c))
        worst = max(worst, diff)
        cost_of = lambda zz: float(problem.cost(zz, p_ref, data, w))  # noqa: E731
        # >0: scipy's optimum has the higher cost (ours is the better minimiser)
        cost_gap = max((cost_of(sol.x) - cost_of(ours.z)) / cost_of(ours.z)
                       for sol in (sol_a, sol_b, sol_c))
        cost_gaps.append(cost_gap)
        (mo, po), (ma, pa), (mb, _), (mc, _) = _fmt(t_ours), _fmt(t_a), _fmt(t_b), _fmt(t_c)
        ratios.append(ma / mo)
        ratios_c.append(mc / mo)
        print(f"{label:<8} {mo * 1e3:9.2f} {po * 1e3:7.2f} {ma * 1e3:8.2f} {pa * 1e3:7.2f} "
              f"{mb * 1e3:8.2f} {mc * 1e3:8.2f} {ma / mo:7.1f} {mb / mo:7.1f} {mc / mo:7.1f} "
              f"{diff:12.2e} {cost_gap:+10.1e}  {ours.evaluations}/{sol_a.nfev}")
    print(f"same optimum: max relative parameter difference {worst:.2e} "
          f"({'within' if worst <= 1e-6 else 'OUTSIDE'} 1e-6); cost of the baselines' optima "
          f"minus ours, relative: max {max(cost_gaps):+.1e}, min {min(cost_gaps):+.1e} "
          f"(>= 0: ours is at least as low)")
    print(f"speed-up over baseline A (same residual Function, interpreted, FD Jacobian): min "
          f"{min(ratios):.1f}x, median {statistics.median(ratios):.1f}x (target >= 10x)")
    print(f"speed-up over baseline C (same residual Function compiled like ours, FD Jacobian): "
          f"min {min(ratios_c):.1f}x, median {statistics.median(ratios_c):.1f}x")

    def all_fits():
        return [fit_model(label.split("+")[0], ds, options, free=free, label=label)
                for label, free in JOBS]
    all_fits()                                   # build and cache the Functions once
    _, t_all = _times(all_fits, max(3, args.repeats // 4))
    m_all, p_all = _fmt(t_all)
    print(f"all {len(JOBS)} default fits (multi-start, no CV), Functions cached: median "
          f"{m_all * 1e3:.1f} ms, p95 {p_all * 1e3:.1f} ms (target < 1000 ms)")
    t0 = time.perf_counter()
    run_table2(StudyConfig(data=str(path), figure=False), dataset=ds)
    print(f"full study with 5-fold CV (no figure): {(time.perf_counter() - t0) * 1e3:.1f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
