"""Metrics of Tables III-IV from a run's targets and its ``cycles.csv``, in the registered vision
frame and in ground truth.

Per frame (``vision``, ``truth``): ``mae_mm`` (mean final tip error over the targets, planar as the
paper's 2-D control), ``mae_pct_arc`` (mean of error / the robot's arc length at that target, %),
``sigma_mm`` and ``sigma_pct_arc`` (their standard deviations, ddof 1), ``norm_err_pct_diag``
(``mae_mm`` / the workspace diagonal, %), ``mean_sheath_catheter_mm`` (mean catheter-sheath tip
distance over every cycle). ``iterations`` is the number of duty cycles run, ``completion_s`` the
rig-clock time spent on the targets (homing excluded).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from ..control import RunResult

__all__ = ["compute_metrics", "chatter_stats", "chattiest_target", "stage_stats", "outcomes_from_cycles", "PAPER",
           "METRIC_KEYS"]

#: The paper's figures (Tables III-IV, IV-D) for the printed comparison, never fitted to.
PAPER = {
    "target": {"mae_mm": 0.67, "mae_pct_arc": 0.66, "sigma_mm": 0.20, "sigma_pct_arc": 0.58,
               "norm_err_pct_diag": 1.06},
    "square": {"mae_mm": 0.72, "mae_pct_arc": 1.11, "sigma_mm": 0.24, "sigma_pct_arc": 0.46,
               "norm_err_pct_diag": 1.99, "mean_sheath_catheter_mm": 3.33, "iterations": 231,
               "completion_s": 603},
    "circle": {"mae_mm": 0.72, "mae_pct_arc": 1.01, "sigma_mm": 0.22, "sigma_pct_arc": 0.37,
               "norm_err_pct_diag": 2.40, "mean_sheath_catheter_mm": 3.09, "iterations": 282,
               "completion_s": 425},
    "phantom": {"mean_sheath_catheter_mm": 3.45, "completion_s": 124},
}

METRIC_KEYS = ("mae_mm", "mae_pct_arc", "sigma_mm", "sigma_pct_arc", "norm_err_pct_diag",
               "mean_sheath_catheter_mm")


def _std(values: np.ndarray) -> float:
    values = values[np.isfinite(values)]
    return float(np.std(values, ddof=1)) if len(values) > 1 else (0.0 if len(values) else math.nan)


def _mean(values: np.ndarray) -> float:
    values = values[np.isfinite(values)]
    return float(np.mean(values)) if len(values) else math.nan


def _frame_metrics(errors_m, arcs_m, distances_mm, diagonal_mm) -> dict:
    err = np.asarray(errors_m, float) * 1e3
    pct = 100 * np.asarray(errors_m, float) / np.asarray(arcs_m, float)
    mae = _mean(err)
    return {"mae_mm": mae, "mae_pct_arc": _mean(pct), "sigma_mm": _std(err),
            "sigma_pct_arc": _std(pct), "norm_err_pct_diag": 100 * mae / diagonal_mm,
            "mean_sheath_catheter_mm": _mean(np.asarray(distances_mm, float))}


def _clean(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def compute_metrics(result: RunResult, cycles: pd.DataFrame, *, experiment: str, rig: str,
                    diagonal_mm: float) -> dict:
    """``metrics.json`` of one run (exactly the keys of the issue; NaN written as null)."""
    outcomes = result.outcomes
    steps = cycles[cycles["mode"] != "end"] if "mode" in cycles else cycles
    steps = steps[steps["mode"] != "stopped"]
    obs_dist = steps["obs_tip_distance_mm"].to_numpy(float) if len(steps) else np.array([])
    if len(steps) and "truth_catheter_x_mm" in steps:
        c = steps[["truth_catheter_x_mm", "truth_catheter_y_mm", "truth_catheter_z_mm"]]
        s = steps[["truth_sheath_x_mm", "truth_sheath_y_mm", "truth_sheath_z_mm"]]
        truth_dist = np.linalg.norm(c.to_numpy(float) - s.to_numpy(float), axis=1)
    else:
        truth_dist = np.array([])
    vision = _frame_metrics([o.error for o in outcomes], [o.arc_length for o in outcomes],
                            obs_dist, diagonal_mm)
    truth = _frame_metrics([o.truth_error for o in outcomes],
                           [o.truth_arc_length for o in outcomes], truth_dist, diagonal_mm)
    out = {"experiment": experiment, "controller": result.controller, "rig": rig,
           "n_targets": len(outcomes), "n_converged": result.n_converged,
           "vision": {k: _clean(v) for k, v in vision.items()},
           "truth": {k: _clean(v) for k, v in truth.items()},
           "iterations": int(result.cycles),
           "completion_s": _clean(float(sum(o.t_end - o.t_start for o in outcomes))),
           "targets": [{"x_mm": o.target[0] * 1e3, "y_mm": o.target[1] * 1e3,
                        "converged": bool(o.converged), "stop_reason": str(o.reason),
                        "cycles": int(o.cycles),
                        "error_mm": _clean(o.error * 1e3),
                        "truth_error_mm": _clean(o.truth_error * 1e3)} for o in outcomes]}
    return out


def chatter_stats(cycles: pd.DataFrame) -> dict:
    """How much a run chattered: mode switches, tendon reversals, deflect<->proportional flips."""
    steps = cycles[~cycles["mode"].isin(["end", "stopped"])]
    switches = flips = reversals = 0
    for _, group in steps.groupby("target"):
        modes = group["mode"].tolist()
        switches += sum(a != b for a, b in zip(modes[:-1], modes[1:]))
        flips += sum({a, b} == {"deflect", "proportional"} for a, b in zip(modes[:-1], modes[1:]))
        tendon = group["cmd_tendon_mm"].fillna(0.0).to_numpy(float)
        signs = np.sign(tendon[np.abs(tendon) > 1e-6])
        reversals += int(np.sum(signs[1:] != signs[:-1]))
    counts = steps["mode"].value_counts().to_dict()
    return {"mode_switches": int(switches), "deflect_proportional_flips": int(flips),
            "tendon_reversals": int(reversals),
            "modes": {str(k): int(v) for k, v in counts.items()}}


def chattiest_target(cycles: pd.DataFrame) -> int:
    """The target with the most mode switches (the lowest index on a tie; 0 for an empty log)."""
    steps = cycles[~cycles["mode"].isin(["end", "stopped"])]
    best, best_n = 0, -1
    for index, group in steps.groupby("target", sort=True):
        modes = group["mode"].tolist()
        n = sum(a != b for a, b in zip(modes[:-1], modes[1:]))
        if n > best_n:
            best, best_n = int(index), n
    return best


def stage_stats(cycles: pd.DataFrame, *, k_p: float | None = None, tolerance_mm: float = 0.5,
                within_mm=(0.5, 0.72, 1.0)) -> dict:
    """Where the duty cycles of a run go: per controller mode, and the proportional stage's pace.

    ``cycles_by_mode``: totals per mode. ``proportional``: ``cycles`` spent in it, the median
    measured contraction of the error per proportional cycle (vision error ratio of consecutive
    proportional cycles above ``tolerance_mm``; eq. (18) with gain K_p ideally gives 1 - K_p), the
    ideal cycles ``sum ceil(ln(tol / e0) / ln(1 - K_p))`` from each target's error ``e0`` on
    entering the stage (with ``k_p``), and the measured ones. ``first_within``: per distance, the
    cycles of the run up to each target's first observation within it (the run would have been
    that long had the step ended there, dwell not counted).
    """
    steps = cycles[~cycles["mode"].isin(["stopped"])]
    out: dict = {"cycles_by_mode": {str(k): int(v) for k, v in
                                    steps[steps["mode"] != "end"]["mode"].value_counts().items()}}
    ratios, ideal, measured, first = [], 0, 0, {float(w): 0 for w in within_mm}
    for _, group in steps.groupby("target"):
        modes = group["mode"].to_numpy(str)
        err = group["error_mm"].to_numpy(float)
        n = int((modes != "end").sum())
        for w in first:
            hit = np.flatnonzero(np.isfinite(err) & (err < w))
            first[w] += int(hit[0]) if len(hit) else n
        prop = np.flatnonzero(modes == "proportional")
        if not len(prop):
            continue
        measured += len(prop)
        e = err[prop]
        consecutive = np.diff(prop) == 1
        ok = consecutive & np.isfinite(e[:-1]) & np.isfinite(e[1:]) & (e[:-1] > tolerance_mm)
        ratios += (e[1:][ok] / e[:-1][ok]).tolist()
        if k_p and np.isfinite(e[0]) and e[0] > tolerance_mm:
            ideal += int(math.ceil(math.log(tolerance_mm / e[0]) / math.log(1.0 - k_p)))
    out["proportional"] = {"cycles": measured,
                           "median_contraction": float(np.median(ratios)) if ratios else None,
                           "ideal_contraction": (1.0 - k_p) if k_p else None,
                           "ideal_cycles": ideal if k_p else None}
    out["first_within_mm"] = {f"{w:g}": c for w, c in first.items()}
    return out


def outcomes_from_cycles(cycles: pd.DataFrame, controller: str = "") -> RunResult:
    """The targets that ended in a ``cycles.csv`` (e.g. of an interrupted run), as a RunResult.

    Only targets with an ``end`` row are included; the arc lengths are those of the observed tip
    (inverse CC) and the true catheter length, as the runner computes them.
    """
    from ..control import TargetOutcome, cc_config
    from ..control.runner import REACHED
    outcomes = []
    for index, group in cycles.groupby("target", sort=True):
        end = group[group["mode"] == "end"]
        if not len(end):
            continue
        e = end.iloc[-1]
        ox, oy = e["obs_catheter_x_mm"] * 1e-3, e["obs_catheter_y_mm"] * 1e-3
        arc = cc_config(float(ox), float(oy))[0] if np.isfinite([ox, oy]).all() else math.nan
        outcomes.append(TargetOutcome(
            int(index), (e["target_x_mm"] * 1e-3, e["target_y_mm"] * 1e-3, e["target_z_mm"] * 1e-3),
            e["stop_reason"] in REACHED, str(e["stop_reason"]), int(e["target_cycle"]),
            float(e["error_mm"]) * 1e-3, float(e["truth_error_mm"]) * 1e-3, arc,
            float(e["truth_catheter_length_mm"]) * 1e-3, float(group["t_obs_s"].iloc[0]),
            float(e["t_obs_s"])))
    return RunResult(controller, tuple(outcomes), None)
