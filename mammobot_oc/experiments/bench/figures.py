"""Figures of a bench (``Figure`` objects; the caller saves them): the distributions of error and
cycles per controller, and the paired scatter of each controller against the baseline."""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

__all__ = ["fig_distributions", "fig_paired", "bench_figures", "FIGURE_METRICS"]

#: Column -> axis label of the figures.
FIGURE_METRICS = {"truth_mae_mm": "MAE, ground truth (mm)", "cycles": "duty cycles"}

_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


def _ok(table: pd.DataFrame) -> pd.DataFrame:
    return table[table["status"] == "ok"]


def _log_scale(metric: str, data) -> bool:
    """Errors on a log axis when they span more than a decade (a run that never converged sits
    tens of mm above sub-mm ones) and are all positive."""
    values = np.concatenate([np.asarray(d, float) for d in data]) if len(data) else np.array([])
    values = values[np.isfinite(values)]
    return (metric.endswith("_mm") and len(values) > 0 and bool(np.all(values > 0))
            and values.max() > 10 * values.min())


def fig_distributions(table: pd.DataFrame, controllers, protocols,
                      metrics=tuple(FIGURE_METRICS)) -> Figure:
    """One panel per (metric, protocol): a box per controller with every run as a dot."""
    ok = _ok(table)
    fig = Figure(figsize=(3.6 * len(protocols), 3.0 * len(metrics)), layout="constrained")
    axes = fig.subplots(len(metrics), len(protocols), squeeze=False)
    for i, metric in enumerate(metrics):
        for j, protocol in enumerate(protocols):
            ax = axes[i][j]
            data = [ok[(ok["protocol"] == protocol) & (ok["controller"] == c)][metric]
                    .dropna().to_numpy(float) for c in controllers]
            present = [k for k, d in enumerate(data) if len(d)]
            if present:
                ax.boxplot([data[k] for k in present], positions=present, widths=0.5,
                           showfliers=False)
            rng = np.random.default_rng(0)  # jitter only, the same every time
            for k in present:
                ax.plot(k + rng.uniform(-0.12, 0.12, len(data[k])), data[k], "o", ms=3.5,
                        alpha=0.7, color=_COLORS[k % len(_COLORS)])
            if _log_scale(metric, data):
                ax.set_yscale("log")
            ax.set_xticks(range(len(controllers)), controllers)
            ax.set_xlim(-0.6, len(controllers) - 0.4)
            ax.set_ylabel(FIGURE_METRICS.get(metric, metric))
            ax.set_title(f"{protocol}: {FIGURE_METRICS.get(metric, metric).split(',')[0]}"
                         f" (n = {max((len(d) for d in data), default=0)})", fontsize=9)
            ax.grid(alpha=0.3)
    return fig


def fig_paired(table: pd.DataFrame, baseline: str, other: str, protocols,
               metrics=tuple(FIGURE_METRICS)) -> Figure:
    """One panel per (metric, protocol): ``other`` against ``baseline`` per (sample, seed),
    with the diagonal; a point below it is a pair ``other`` won."""
    ok = _ok(table)
    fig = Figure(figsize=(3.4 * len(protocols), 3.2 * len(metrics)), layout="constrained")
    axes = fig.subplots(len(metrics), len(protocols), squeeze=False)
    for i, metric in enumerate(metrics):
        for j, protocol in enumerate(protocols):
            ax = axes[i][j]
            part = ok[ok["protocol"] == protocol]
            a = part[part["controller"] == baseline].set_index(["sample", "seed"])[metric]
            b = part[part["controller"] == other].set_index(["sample", "seed"])[metric]
            pairs = pd.concat([a.rename("a"), b.rename("b")], axis=1, join="inner").dropna()
            ax.plot(pairs["a"], pairs["b"], "o", ms=4, alpha=0.75, color="tab:orange")
            if len(pairs):
                log = _log_scale(metric, [pairs.to_numpy(float).ravel()])
                lo = float(pairs.min().min()) / 1.3 if log else float(min(pairs.min().min(), 0.0))
                hi = float(pairs.max().max()) * (1.3 if log else 1.05) or 1.0
                ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)
                if log:
                    ax.set_xscale("log")
                    ax.set_yscale("log")
                ax.set_xlim(lo, hi)
                ax.set_ylim(lo, hi)
            label = FIGURE_METRICS.get(metric, metric)
            ax.set_xlabel(f"{baseline}: {label}")
            ax.set_ylabel(f"{other}: {label}")
            below = int((pairs["b"] < pairs["a"]).sum())
            ax.set_title(f"{protocol}: {other} better in {below}/{len(pairs)}", fontsize=9)
            ax.set_aspect("equal", adjustable="box")
            ax.grid(alpha=0.3)
    return fig


def bench_figures(table: pd.DataFrame, config) -> dict:
    """Every figure of a bench by file stem (``distributions``, ``paired_<other>``)."""
    figs = {"distributions": fig_distributions(table, config.controllers, config.protocols)}
    for other in config.controllers[1:]:
        figs[f"paired_{other}"] = fig_paired(table, config.controllers[0], other,
                                             config.protocols)
    return figs
