"""The bench's statistics: spread per controller and protocol, paired differences, win rates.

Paired differences are ``other - baseline`` (the baseline is the first controller of the bench,
``switching`` in the shipped one) over the (sample, seed) pairs both finished; the interval of
the mean difference is given two ways: Student's t (normal differences) and a seeded percentile
bootstrap (no shape assumed). The win rate counts a pair as won when ``other`` is strictly better
(lower error or cycles, higher converged fraction), a tie as half a win.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy import stats

__all__ = ["summarize", "summary_text", "paired_differences", "SUMMARY_METRICS",
           "PAIRED_METRICS"]

#: Columns summarised per controller and protocol.
SUMMARY_METRICS = ("truth_mae_mm", "vision_mae_mm", "truth_sigma_mm", "truth_norm_err_pct_diag",
                   "truth_mean_sheath_catheter_mm", "cycles", "converged_frac", "completion_s",
                   "fallbacks", "wall_s")

#: Paired comparisons: column -> True when lower is better.
PAIRED_METRICS = {"truth_mae_mm": True, "vision_mae_mm": True, "cycles": True,
                  "converged_frac": False}

#: Seed of the bootstrap resampling (fixed: the summary is a function of the table).
BOOTSTRAP_SEED = 20260413


def _f(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _spread(values: np.ndarray) -> dict:
    v = values[np.isfinite(values)]
    if not len(v):
        return {"n": 0, "median": None, "q25": None, "q75": None, "mean": None, "std": None,
                "min": None, "max": None}
    return {"n": int(len(v)), "median": _f(np.median(v)), "q25": _f(np.percentile(v, 25)),
            "q75": _f(np.percentile(v, 75)), "mean": _f(np.mean(v)),
            "std": _f(np.std(v, ddof=1)) if len(v) > 1 else 0.0,
            "min": _f(np.min(v)), "max": _f(np.max(v))}


def paired_differences(table: pd.DataFrame, protocol: str, baseline: str, other: str,
                       metric: str, *, lower_is_better: bool = True, confidence: float = 0.95,
                       bootstrap: int = 2000) -> dict:
    """``other - baseline`` of ``metric`` over the (sample, seed) pairs of ``protocol``."""
    ok = table[(table["protocol"] == protocol) & (table["status"] == "ok")]
    a = ok[ok["controller"] == baseline].set_index(["sample", "seed"])[metric]
    b = ok[ok["controller"] == other].set_index(["sample", "seed"])[metric]
    joined = pd.concat([a.rename("a"), b.rename("b")], axis=1, join="inner").dropna()
    d = (joined["b"] - joined["a"]).to_numpy(float)
    out = {"protocol": protocol, "metric": metric, "baseline": baseline, "other": other,
           "difference": f"{other} - {baseline}", "n_pairs": int(len(d)),
           "lower_is_better": lower_is_better, "confidence": confidence}
    if not len(d):
        return dict(out, mean=None, median=None, t_ci=None, bootstrap_ci=None, win_rate=None,
                    wins=0, ties=0, losses=0)
    better = d < 0 if lower_is_better else d > 0
    worse = d > 0 if lower_is_better else d < 0
    wins, losses = int(better.sum()), int(worse.sum())
    ties = len(d) - wins - losses
    alpha = 1 - confidence
    if len(d) > 1:
        sem = np.std(d, ddof=1) / math.sqrt(len(d))
        half = float(stats.t.ppf(1 - alpha / 2, len(d) - 1) * sem)
        t_ci = [_f(d.mean() - half), _f(d.mean() + half)]
        rng = np.random.default_rng(BOOTSTRAP_SEED)
        means = d[rng.integers(0, len(d), size=(bootstrap, len(d)))].mean(axis=1)
        boot = [_f(np.percentile(means, 100 * alpha / 2)),
                _f(np.percentile(means, 100 * (1 - alpha / 2)))]
    else:
        t_ci = boot = None
    return dict(out, mean=_f(d.mean()), median=_f(np.median(d)), t_ci=t_ci, bootstrap_ci=boot,
                win_rate=_f((wins + 0.5 * ties) / len(d)), wins=wins, ties=ties, losses=losses)


def summarize(table: pd.DataFrame, config, *, n_runs: int) -> dict:
    """The contents of ``summary.json`` (``config``: the :class:`BenchConfig`)."""
    failed = table[table["status"] != "ok"]
    groups = []
    for protocol in config.protocols:
        for controller in config.controllers:
            part = table[(table["protocol"] == protocol) & (table["controller"] == controller)
                         & (table["status"] == "ok")]
            groups.append({"protocol": protocol, "controller": controller, "n_runs": int(len(part)),
                           "metrics": {m: _spread(part[m].to_numpy(float))
                                       for m in SUMMARY_METRICS},
                           "unconverged": _reason_counts(part)})
    baseline = config.controllers[0]
    paired = [paired_differences(table, protocol, baseline, other, metric, lower_is_better=lower,
                                 confidence=config.confidence, bootstrap=config.bootstrap)
              for protocol in config.protocols for other in config.controllers[1:]
              for metric, lower in PAIRED_METRICS.items()]
    return {"bench": config.to_dict(), "n_runs": n_runs, "n_finished": int(len(table)),
            "n_failed": int(len(failed)), "failed": failed["run_id"].tolist(),
            "groups": groups, "paired": paired}


def _reason_counts(part: pd.DataFrame) -> dict:
    """Unconverged reference points of a group by stop reason, summed over its runs."""
    counts: dict[str, int] = {}
    if "unconverged" not in part:
        return counts
    for cell in part["unconverged"]:
        if not isinstance(cell, str):           # an empty cell: every point converged
            continue
        for item in filter(None, (x.strip() for x in cell.split(";"))):
            reason, _, n = item.rpartition(" x")
            counts[reason] = counts.get(reason, 0) + int(n)
    return dict(sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


def _n(v, digits=3) -> str:
    return "n/a" if v is None else f"{v:.{digits}f}"


def summary_text(summary: dict) -> str:
    """The summary as printed by ``mammobot-oc bench``."""
    lines = [f"bench: {summary['n_finished']}/{summary['n_runs']} runs in the table, "
             f"{summary['n_failed']} failed"]
    lines.append(f"{'protocol':9s}{'controller':14s}{'n':>4s}  {'truth MAE mm median [IQR]':28s}"
                 f"{'cycles median [IQR]':24s}{'converged':>10s}{'wall s':>8s}")
    for g in summary["groups"]:
        m = g["metrics"]
        mae, cyc = m["truth_mae_mm"], m["cycles"]
        lines.append(f"{g['protocol']:9s}{g['controller']:14s}{g['n_runs']:4d}  "
                     f"{_n(mae['median']):>7s} [{_n(mae['q25'])}, {_n(mae['q75'])}]".ljust(55)
                     + f"{_n(cyc['median'], 0):>5s} [{_n(cyc['q25'], 0)}, {_n(cyc['q75'], 0)}]"
                     .ljust(24) + f"{_n(m['converged_frac']['mean'], 2):>10s}"
                     f"{_n(m['wall_s']['median'], 1):>8s}")
    for g in summary["groups"]:
        if g.get("unconverged"):
            lines.append(f"  not converged, {g['protocol']} {g['controller']}: " + ", ".join(
                f"{reason} {n}" for reason, n in g["unconverged"].items()))
    if summary["paired"]:
        level = int(round(100 * summary["paired"][0]["confidence"]))
        lines.append(f"paired differences (mean, {level}% t and bootstrap intervals, win rate):")
    for p in summary["paired"]:
        t = p["t_ci"] or [None, None]
        b = p["bootstrap_ci"] or [None, None]
        lines.append(f"  {p['protocol']:8s}{p['difference']:20s}{p['metric']:16s}n={p['n_pairs']:<4d}"
                     f"{_n(p['mean']):>9s}  t [{_n(t[0])}, {_n(t[1])}]  boot [{_n(b[0])}, "
                     f"{_n(b[1])}]  win {_n(p['win_rate'], 2)}")
    return "\n".join(lines)
