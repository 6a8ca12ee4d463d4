"""Figures in the spirit of the paper's Figs. 6-8 and 10, built as matplotlib ``Figure`` objects.

No backend is chosen here (``matplotlib.figure.Figure`` renders to PNG without pyplot); the
caller saves with ``fig.savefig(path)``. Inputs are ``cycles.csv`` frames (mm at this edge).
"""

from __future__ import annotations

from typing import Mapping

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

__all__ = ["fig_positioning", "fig_converged", "fig_trajectory", "fig_phantom", "fig_modes",
           "fig_compare"]


def _log_if_positive(ax) -> None:
    """Log scale when something positive is drawn (matplotlib refuses it otherwise)."""
    values = np.concatenate([np.asarray(line.get_ydata(), float) for line in ax.get_lines()]
                            or [np.array([])])
    if np.any(np.isfinite(values) & (values > 0)):
        ax.set_yscale("log")


def _steps(cycles: pd.DataFrame) -> pd.DataFrame:
    return cycles[cycles["mode"] != "stopped"]


def fig_positioning(runs: Mapping[str, pd.DataFrame], target: int = 0, *,
                    truth: bool = True) -> Figure:
    """Fig. 6: tip x, y and distance to the target against cycles, one line per controller."""
    fig = Figure(figsize=(7.0, 7.0), constrained_layout=True)
    axes = fig.subplots(3, 1, sharex=True)
    prefix = "truth_catheter" if truth else "obs_catheter"
    for name, cycles in runs.items():
        c = _steps(cycles)
        c = c[c["target"] == target]
        n = c["target_cycle"].to_numpy(float)
        x, y = c[f"{prefix}_x_mm"].to_numpy(float), c[f"{prefix}_y_mm"].to_numpy(float)
        tx, ty = c["target_x_mm"].to_numpy(float), c["target_y_mm"].to_numpy(float)
        axes[0].plot(n, x, label=name)
        axes[1].plot(n, y, label=name)
        axes[2].plot(n, np.hypot(x - tx, y - ty), label=name)
        if len(c):
            axes[0].axhline(tx[0], color="red", lw=0.8, ls="--")
            axes[1].axhline(ty[0], color="red", lw=0.8, ls="--")
    axes[0].set_ylabel("x [mm]")
    axes[1].set_ylabel("y [mm]")
    axes[2].set_ylabel("distance to target [mm]")
    _log_if_positive(axes[2])
    axes[2].set_xlabel("duty cycle")
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"target {target}: tip ({'ground truth' if truth else 'vision'}) against "
                      f"cycles")
    return fig


def fig_converged(metrics: Mapping, cycles: pd.DataFrame) -> Figure:
    """Fig. 7: converged positions (vision and truth) against the targets."""
    fig = Figure(figsize=(5.0, 7.0), constrained_layout=True)
    ax = fig.add_subplot()
    ends = cycles[cycles["mode"] == "end"]
    tx = [t["x_mm"] for t in metrics["targets"]]
    ty = [t["y_mm"] for t in metrics["targets"]]
    ax.plot(tx, ty, "o", mfc="none", mec="red", ms=9, label="targets")
    ax.plot(ends["obs_catheter_x_mm"], ends["obs_catheter_y_mm"], "g.", label="converged (vision)")
    if ends["truth_catheter_x_mm"].notna().any():
        ax.plot(ends["truth_catheter_x_mm"], ends["truth_catheter_y_mm"], "kx", ms=5,
                label="converged (truth)")
    for t in metrics["targets"]:
        if not t["converged"]:
            ax.annotate("not converged", (t["x_mm"], t["y_mm"]), fontsize=7, color="red")
    ax.set_xlabel("x [mm] (lateral)")
    ax.set_ylabel("y [mm] (insertion)")
    ax.set_aspect("equal")
    ax.legend(fontsize=8)
    ax.set_title(f"{metrics['controller']}: {metrics['n_converged']}/{metrics['n_targets']} "
                 f"converged, truth MAE {_fmt(metrics['truth']['mae_mm'])} mm")
    return fig


def _fmt(v) -> str:
    return "n/a" if v is None else f"{v:.3f}"


def fig_trajectory(metrics: Mapping, cycles: pd.DataFrame, reference_mm: np.ndarray,
                   curve_mm: np.ndarray | None = None) -> Figure:
    """Fig. 8: the tip's path (zig-zag of the duty cycle) against the reference."""
    fig = Figure(figsize=(6.0, 7.0), constrained_layout=True)
    ax = fig.add_subplot()
    c = _steps(cycles)
    ref = np.asarray(reference_mm, float)
    line = curve_mm if curve_mm is not None else np.vstack([ref, ref[:1]])
    ax.plot(line[:, 0], line[:, 1], "r-", lw=1, label="reference")
    ax.plot(ref[:, 0], ref[:, 1], "o", mfc="none", mec="red", label="reference targets")
    ax.plot(c["obs_catheter_x_mm"], c["obs_catheter_y_mm"], "g-", lw=0.7, label="tip (vision)")
    if c["truth_catheter_x_mm"].notna().any():
        ax.plot(c["truth_catheter_x_mm"], c["truth_catheter_y_mm"], "k-", lw=0.4, alpha=0.5,
                label="tip (truth)")
    ends = cycles[cycles["mode"] == "end"]
    ax.plot(ends["obs_catheter_x_mm"], ends["obs_catheter_y_mm"], "r.", label="reached")
    ax.set_xlabel("x [mm] (lateral)")
    ax.set_ylabel("y [mm] (insertion)")
    ax.set_aspect("equal")
    ax.legend(fontsize=8)
    ax.set_title(f"{metrics['experiment']} ({metrics['controller']}): truth MAE "
                 f"{_fmt(metrics['truth']['mae_mm'])} mm, {metrics['iterations']} cycles")
    return fig


def fig_phantom(metrics: Mapping, cycles: pd.DataFrame, phantom, penetrations: Mapping) -> Figure:
    """Fig. 10: the catheter tip's path into each branch with the duct's walls.

    The walls are the boundary of the lumen (the union of every branch's tube), drawn as the zero
    contour of the wall distance; each leg of the reference (a branch, the way back from one) is
    one line; the reference points are red (waypoints small, a branch's end large); the cycles
    whose tip body was past a wall are marked with crosses.
    """
    fig = Figure(figsize=(6.0, 7.0), constrained_layout=True)
    ax = fig.add_subplot()
    lines = np.vstack([phantom.centreline_m(b) for b in phantom.names]) * 1e3
    pad = phantom.half_width * 1e3 + 2.0
    gx = np.linspace(lines[:, 0].min() - pad, lines[:, 0].max() + pad, 240)
    gy = np.linspace(min(lines[:, 1].min(), 0.0) - pad, lines[:, 1].max() + pad, 320)
    X, Y = np.meshgrid(gx, gy)
    dist = phantom.wall_distance_m(np.column_stack([X.ravel(), Y.ravel()]) * 1e-3) * 1e3
    ax.contourf(X, Y, dist.reshape(X.shape), levels=[-1e9, 0.0], colors=["#e8eef6"])
    ax.contour(X, Y, dist.reshape(X.shape), levels=[0.0], colors=["0.3"], linewidths=1.2)
    for branch in phantom.names:
        line = phantom.centreline_m(branch) * 1e3
        ax.plot(line[:, 0], line[:, 1], color="0.6", lw=0.6, ls=":")
        ax.annotate(branch, line[-1] + np.array([0.8, 0.8]), fontsize=12)
    groups = metrics.get("_groups")
    c = _steps(cycles)
    if groups is not None:
        ref = phantom.points_m()[:len(groups)] * 1e3
        ends = [i for i in phantom.ends().values() if i < len(ref)]
        ax.plot(ref[:, 0], ref[:, 1], "r.", ms=4, label="reference points")
        ax.plot(ref[ends, 0], ref[ends, 1], "o", mfc="none", mec="red", ms=8,
                label="branch ends")
    prefix = "truth_catheter" if c["truth_catheter_x_mm"].notna().any() else "obs_catheter"
    for branch, part in _by_branch(c, groups):
        pen = penetrations.get(branch, {})
        label = f"{branch}: {pen.get('count', 0)} penetrations"
        if pen.get("time_s") is not None:
            label += f", {pen['time_s']:.0f} s"
        ax.plot(part[f"{prefix}_x_mm"], part[f"{prefix}_y_mm"], lw=0.9, label=label)
    pts = c[[f"{prefix}_x_mm", f"{prefix}_y_mm"]].to_numpy(float)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts):
        out = phantom.penetration_m(pts * 1e-3) > 0
        if out.any():
            ax.plot(pts[out, 0], pts[out, 1], "kx", ms=4, label="tip past a wall")
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm] (lateral)")
    ax.set_ylabel("y [mm] (insertion)")
    ax.legend(fontsize=7, loc="lower right")
    total = penetrations.get("total", {})
    ax.set_title(f"phantom ({metrics.get('controller', '')}): catheter tip "
                 f"({'truth' if prefix.startswith('truth') else 'vision'})"
                 + (f", {total['time_s']:.0f} s, {total['count']} penetrations"
                    if "time_s" in total else ""), fontsize=9)
    return fig


def _by_branch(cycles: pd.DataFrame, groups):
    if groups is None:
        yield "all", cycles
        return
    labels = np.asarray(groups)[cycles["target"].to_numpy(int)]
    for b in dict.fromkeys(groups):
        yield b, cycles[labels == b]


def _offset(line: np.ndarray, d: float) -> np.ndarray:
    tangent = np.gradient(line, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])
    return line + d * normal


def fig_modes(runs: Mapping[str, pd.DataFrame], target: int = 0) -> Figure:
    """The switching controllers' modes and tendon commands against cycles (the chatter)."""
    order = ["align", "insert", "deflect", "proportional", "hold", "settled", "no-feedback"]
    fig = Figure(figsize=(7.0, 5.5), constrained_layout=True)
    axes = fig.subplots(3, 1, sharex=True)
    for name, cycles in runs.items():
        c = _steps(cycles)
        c = c[(c["target"] == target) & (c["mode"] != "end")]
        n = c["target_cycle"].to_numpy(float)
        level = [order.index(m) if m in order else len(order) for m in c["mode"]]
        axes[0].step(n, level, where="post", label=name)
        axes[1].step(n, c["cmd_tendon_mm"].fillna(0.0), where="post", label=name)
        axes[2].plot(n, c["error_mm"], label=name)
    axes[0].set_yticks(range(len(order)), order, fontsize=7)
    axes[0].set_ylabel("mode")
    axes[1].set_ylabel("tendon command [mm]")
    axes[2].set_ylabel("error (vision) [mm]")
    _log_if_positive(axes[2])
    axes[2].set_xlabel("duty cycle")
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"target {target}: modes and tendon commands")
    return fig


def fig_compare(metrics: Mapping[str, Mapping]) -> Figure:
    """Fig. 6 over every target: final error (truth, else vision) and cycles per target, one
    marker series per controller (``metrics``: controller name -> its ``metrics.json``)."""
    fig = Figure(figsize=(7.0, 5.5), constrained_layout=True)
    axes = fig.subplots(2, 1, sharex=True)
    markers = "os^dvx"
    for k, (name, m) in enumerate(metrics.items()):
        targets = m["targets"]
        idx = np.arange(len(targets))
        err = np.array([t["truth_error_mm"] if t["truth_error_mm"] is not None else
                        (t["error_mm"] if t["error_mm"] is not None else np.nan)
                        for t in targets], float)
        conv = np.array([t["converged"] for t in targets], bool)
        mk = markers[k % len(markers)]
        line, = axes[0].plot(idx, err, mk, mfc="none", ls="-", lw=0.5,
                             label=f"{name}: {int(conv.sum())}/{len(targets)} converged")
        axes[0].plot(idx[conv], err[conv], mk, color=line.get_color())
        axes[1].plot(idx, [t["cycles"] for t in targets], mk, ls="-", lw=0.5,
                     color=line.get_color(), label=name)
    axes[0].set_ylabel("final error [mm]")
    _log_if_positive(axes[0])
    axes[1].set_ylabel("cycles")
    axes[1].set_xlabel("target (filled: converged)")
    axes[0].legend(fontsize=8)
    axes[0].set_title("controllers on the same targets")
    return fig
