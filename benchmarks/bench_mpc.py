"""Solve time of the MPC: every solver on the same receding-horizon problem, against do-mpc.

    python benchmarks/bench_mpc.py [--horizons 10 20 40] [--steps 200] [--jit] [--json FILE]

The problem is the project's (:mod:`mammobot_oc.control.mpc_problem`): the identified M2 model
(fitted to the shipped sweep), the sim rig's ``ActuatorLimits``, the soft alignment constraint. A
200-step closed loop is recorded once (a plant with EI_c 15 % stiffer than the model, the output
disturbance filter of the controller, four targets from the retracted start, each previewed by
the ramp reference), and every solver then solves that same sequence of problems, warm-started
from its own shifted previous solution; do-mpc (5.x, ipopt, the same model, costs, bounds and
constraints written in its API; the ``bench`` extra) solves the same sequence with ``make_step``.
Reported per solver: median / p95 / p99 wall time per solve (the whole call: warm start, solver,
the plan's feasibility check; do-mpc: ``make_step``), median CPU time, iterations,
failures (a failed or infeasible plan), the first-move difference to ipopt's, and the ratio of
do-mpc's median to the solver's median (measured in the same run).

The machine is shared: run it several times and report the ranges (the load is printed).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mammobot_oc.control.model import ControlModel  # noqa: E402
from mammobot_oc.control.mpc_model import PredictionModel  # noqa: E402
from mammobot_oc.control.mpc_problem import (MM, SOLVERS, MpcBounds, MpcProblem,  # noqa: E402
                                             MpcWeights, ramp_reference)

TARGETS_MM = [(12.0, 60.0), (18.0, 50.0), (6.0, 70.0), (15.0, 62.0)]
PRESSURE_PA = 3.675e3        # the low pressure (105 kPa abs), when the cameras see the robot
PLANT_STIFFNESS = 1.15       # the plant's EI_c relative to the model's
ALPHA = 0.5                  # output-disturbance filter gain (controllers/mpc.yaml)


def rig_bounds() -> MpcBounds:
    from mammobot_oc.rig import load_rig
    with load_rig("sim", seed=0) as rig:
        return MpcBounds.from_limits(rig.limits, 6e-3)


def record(pm: PredictionModel, params, bounds: MpcBounds, N: int, steps: int):
    """The closed loop whose problems every solver solves: a list of (x0, w, reference)."""
    plant = np.array(params) * np.array([PLANT_STIFFNESS, 1.0])
    prob = MpcProblem(pm, N, "sqpmethod")
    weights = MpcWeights()
    x = np.zeros(3)
    w = np.zeros(2)
    per_target = steps // len(TARGETS_MM)
    seq = []
    for k in range(steps):
        target = np.array(TARGETS_MM[min(k // per_target, len(TARGETS_MM) - 1)]) / MM
        y = pm.predict_tip(x, PRESSURE_PA, plant)
        raw = y - pm.predict_tip(x, PRESSURE_PA, params)
        w = raw if k == 0 else w + ALPHA * (raw - w)
        ref, states = ramp_reference(pm, x, target - w, horizon=N, pressure_pa=PRESSURE_PA,
                                     model_params=params, bounds=bounds, return_states=True)
        ref = ref + w
        seq.append((x.copy(), w.copy(), ref, states))
        p = prob.parameters(disturbance_m=w, reference_m=ref, pressure_pa=PRESSURE_PA,
                            model_params=params, weights=weights)
        sol = prob.solve(p, prob.bounds(bounds, x), guess_states=states)
        move = sol.first_move if sol.success else np.zeros(2)
        x = pm.simulate(x, [np.clip(move, [-bounds.insert_per_cycle_m, -bounds.tendon_per_cycle_m],
                                    [bounds.insert_per_cycle_m, bounds.tendon_per_cycle_m])])[-1]
    return seq, x


def run_casadi(pm, params, bounds, N, seq, solver, jit):
    t0 = time.perf_counter()
    prob = MpcProblem(pm, N, solver, jit=jit)
    build_s = time.perf_counter() - t0
    weights = MpcWeights()
    wall, cpu, its, moves, fails = [], [], [], [], 0
    for x, w, ref, states in seq:
        p = prob.parameters(disturbance_m=w, reference_m=ref, pressure_pa=PRESSURE_PA,
                            model_params=params, weights=weights)
        b = prob.bounds(bounds, x)
        t0, c0 = time.perf_counter(), time.process_time()
        sol = prob.solve(p, b, guess_states=states)      # warm start, solve, plan check
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - t0)
        its.append(sol.iterations)
        fails += not sol.success
        moves.append(sol.first_move)
    return dict(wall=np.array(wall), cpu=np.array(cpu), its=np.array(its), moves=np.array(moves),
                fails=fails, build_s=build_s)


def run_do_mpc(pm, params, bounds, N, seq):
    """The same problem in do-mpc's API (discrete model, ipopt), solved with ``make_step``."""
    import casadi as ca
    import do_mpc
    wt = MpcWeights()
    model = do_mpc.model.Model("discrete")
    x = model.set_variable("_x", "x", shape=(3, 1))          # mm
    u = model.set_variable("_u", "u", shape=(3, 1))          # mm: du_l, du_d, slack
    ref = model.set_variable("_tvp", "ref", shape=(2, 1))
    wy = model.set_variable("_tvp", "w_y", shape=(2, 1))
    model.set_rhs("x", x + ca.vertcat(u[0], u[1], 0.0))
    tip = MM * pm.tip(x / MM, PRESSURE_PA, np.asarray(params)) + wy
    err = tip - ref
    model.set_expression("tip_cost", ca.sumsqr(err))
    model.setup()
    mpc = do_mpc.controller.MPC(model)
    mpc.settings.n_horizon = N
    mpc.settings.t_step = 1.0
    mpc.settings.store_full_solution = False
    mpc.settings.nlpsol_opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": 0,
                                "ipopt.tol": 1e-6, "ipopt.max_iter": 50}
    mpc.set_objective(mterm=wt.terminal * model.aux["tip_cost"],
                      lterm=(wt.tip * model.aux["tip_cost"] + wt.insert * u[0] ** 2
                             + wt.tendon * u[1] ** 2 + wt.slack_linear * u[2]
                             + wt.slack_quadratic * u[2] ** 2))
    mpc.bounds["lower", "_u", "u"] = np.array([-MM * bounds.insert_per_cycle_m,
                                               -MM * bounds.tendon_per_cycle_m, 0.0])
    mpc.bounds["upper", "_u", "u"] = np.array([MM * bounds.insert_per_cycle_m,
                                               MM * bounds.tendon_per_cycle_m, 1e3])
    mpc.bounds["lower", "_x", "x"] = np.array([MM * bounds.catheter_length_range_m[0],
                                               MM * bounds.tendon_range_m[0], -1e3])
    mpc.bounds["upper", "_x", "x"] = np.array([MM * bounds.catheter_length_range_m[1],
                                               MM * bounds.tendon_range_m[1], 1e3])
    thr = MM * bounds.align_threshold_m
    mpc.set_nl_cons("lead_hi", x[2] - u[2], ub=thr)
    mpc.set_nl_cons("lead_lo", -x[2] - u[2], ub=thr)
    mpc.set_nl_cons("travel_hi", x[0], ub=MM * bounds.insert_travel_range_m[1])
    template = mpc.get_tvp_template()
    current = {"ref": MM * seq[0][2], "w": MM * seq[0][1]}

    def tvp_fun(t_now):
        for k in range(N + 1):
            template["_tvp", k, "ref"] = current["ref"][k]
            template["_tvp", k, "w_y"] = current["w"]
        return template

    mpc.set_tvp_fun(tvp_fun)
    mpc.setup()
    wall, cpu, its, moves = [], [], [], []
    first = True
    for x0, w, reference, _ in seq:
        current["ref"], current["w"] = MM * reference, MM * w
        x0_mm = (MM * x0).reshape(-1, 1)
        if first:
            mpc.x0 = x0_mm
            mpc.set_initial_guess()
            first = False
        t0, c0 = time.perf_counter(), time.process_time()
        u0 = mpc.make_step(x0_mm)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        its.append(int(mpc.solver_stats.get("iter_count", -1)))
        moves.append(np.asarray(u0).ravel()[:2] / MM)
    return dict(wall=np.array(wall), cpu=np.array(cpu), its=np.array(its), moves=np.array(moves),
                fails=0, build_s=float("nan"))


def summary(r, reference_moves=None):
    ms = 1e3 * r["wall"]
    out = {"median_ms": float(np.median(ms)), "p95_ms": float(np.percentile(ms, 95)),
           "p99_ms": float(np.percentile(ms, 99)), "max_ms": float(ms.max()),
           "cpu_median_ms": float(np.median(1e3 * r["cpu"])),
           "iterations_median": float(np.median(r["its"])), "iterations_max": int(r["its"].max()),
           "failures": int(r["fails"]), "build_s": r["build_s"]}
    if reference_moves is not None:
        out["max_move_diff_to_ipopt_mm"] = float(1e3 * np.max(np.abs(r["moves"] - reference_moves)))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--horizons", type=int, nargs="+", default=[10, 20, 40])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--jit", action="store_true", help="also the C-compiled rti and sqpmethod")
    ap.add_argument("--no-do-mpc", action="store_true", help="skip do-mpc (not installed)")
    ap.add_argument("--solvers", nargs="+", default=None,
                    help="only these (of ipopt fatrop sqpmethod rti rti-jit sqpmethod-jit); "
                         "ipopt is always run, its moves are the reference")
    ap.add_argument("--json", type=Path, help="write the figures to this file")
    args = ap.parse_args(argv)
    if args.steps < 10 or any(n < 2 for n in args.horizons):
        ap.error("--steps must be >= 10 and every horizon >= 2")
    known = list(SOLVERS) + ["rti-jit", "sqpmethod-jit"]
    bad = [n for n in (args.solvers or []) if n not in known]
    if bad:
        ap.error(f"--solvers: unknown {bad[0]!r}; choose from {', '.join(known)}")
    warnings.simplefilter("ignore")
    model = ControlModel.fit_dataset("M2")
    pm = PredictionModel(model.model)
    params = model.values
    bounds = rig_bounds()
    load = os.getloadavg()
    print(f"load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f} on {os.cpu_count()} cores; "
          f"M2 EI_c={params[0]:.4g} N m^2, E_t={params[1]:.4g} Pa; {args.steps} steps", flush=True)
    results = {"steps": args.steps, "load_average": list(load), "cores": os.cpu_count(),
               "horizons": {}}
    for N in args.horizons:
        seq, x_end = record(pm, params, bounds, N, args.steps)
        names = list(SOLVERS) + (["rti-jit", "sqpmethod-jit"] if args.jit else [])
        if args.solvers:
            names = ["ipopt"] + [n for n in args.solvers if n != "ipopt"]
        runs = {}
        for name in names:
            solver, jit = name.replace("-jit", ""), name.endswith("-jit")
            print(f"N={N}: {name} ...", flush=True)
            runs[name] = run_casadi(pm, params, bounds, N, seq, solver, jit)
        ref_moves = runs["ipopt"]["moves"]
        table = {name: summary(r, ref_moves) for name, r in runs.items()}
        entry = {"solvers": table}
        if not args.no_do_mpc:
            print(f"N={N}: do-mpc ...", flush=True)
            dm = summary(run_do_mpc(pm, params, bounds, N, seq), ref_moves)
            entry["do_mpc"] = dm
            entry["do_mpc_median_ms"] = dm["median_ms"]
            entry["do_mpc_cpu_median_ms"] = dm["cpu_median_ms"]
            for row in table.values():
                row["ratio_to_do_mpc"] = dm["median_ms"] / row["median_ms"]
                # CPU time is what preemption on a shared machine does not inflate
                row["cpu_ratio_to_do_mpc"] = dm["cpu_median_ms"] / row["cpu_median_ms"]
        ok = {k: v for k, v in table.items() if v["failures"] == 0} or table
        entry["best_solver"] = min(ok, key=lambda k: ok[k]["median_ms"])
        results["horizons"][str(N)] = entry
        print(f"\nN = {N} ({args.steps} solves each; best {entry['best_solver']})")
        print(f"{'solver':15s} {'median':>8s} {'p95':>8s} {'p99':>8s} {'cpu med':>8s} "
              f"{'iters':>6s} {'fail':>5s} {'x do-mpc':>9s} {'x cpu':>7s} {'move diff':>10s}")
        rows = list(table.items()) + ([("do-mpc", entry["do_mpc"])] if "do_mpc" in entry else [])
        for name, row in rows:
            ratio = row.get("ratio_to_do_mpc", float("nan"))
            cpu_ratio = row.get("cpu_ratio_to_do_mpc", float("nan"))
            print(f"{name:15s} {row['median_ms']:8.3f} {row['p95_ms']:8.3f} {row['p99_ms']:8.3f} "
                  f"{row['cpu_median_ms']:8.3f} {row['iterations_median']:6.1f} "
                  f"{row['failures']:5d} {ratio:9.1f} {cpu_ratio:7.1f} "
                  f"{row['max_move_diff_to_ipopt_mm']:10.2e}")
        print("(ms per solve, wall; 'x do-mpc' / 'x cpu': do-mpc's median over this one, wall / CPU; "
          "'move diff' = largest first-move difference to ipopt, mm)\n",
              flush=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2, allow_nan=True))
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
