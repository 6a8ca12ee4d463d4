"""The growth trace of a simulated rig: sheath and catheter length over every twin step (a figure).

What ``mammobot-oc twin --figure FILE.png`` draws from :attr:`mammobot_oc.rig.SimExecutor.trace`:
the sheath's staircase of growth cycles, with the set-back of each low-pressure phase and the
growth stalls of a perturbed twin (:mod:`mammobot_oc.twin.perturbations`) shaded.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

__all__ = ["fig_growth_trace", "growth_trace_stats"]


def growth_trace_stats(trace: pd.DataFrame, p_threshold_kpa: float) -> dict:
    """Figures of one trace: net sheath growth per growth cycle, the mean set-back of the low phases
    (peak of each phase above the growth threshold ``p_threshold_kpa`` (gauge) minus the end of
    the following phase below it) and the stalled time."""
    t = trace["t_s"].to_numpy(float)
    sheath = trace["sheath_length_mm"].to_numpy(float)
    high = trace["pressure_kpa_gauge"].to_numpy(float) > p_threshold_kpa
    # phase boundaries: where the pressure level changes
    edges = np.flatnonzero(np.diff(high.astype(int))) + 1
    segments = np.split(np.arange(len(t)), edges)
    setbacks = []
    for a, b in zip(segments[:-1], segments[1:]):
        if high[a[0]] and not high[b[0]]:
            setbacks.append(sheath[a].max() - sheath[b[-1]])
    dt = np.diff(np.concatenate([[0.0], t]))
    duration = float(t[-1]) if len(t) else 0.0
    cycles = sum(1 for seg in segments if len(seg) and high[seg[0]])     # growth (high) phases
    return {"duration_s": duration, "cycles": cycles,
            "growth_per_cycle_mm": float(sheath[-1] / cycles) if cycles else float("nan"),
            "mean_setback_mm": float(np.mean(setbacks)) if setbacks else 0.0,
            "stalled_s": float(np.sum(dt[trace["growth_stall"].to_numpy(bool)]))}


def fig_growth_trace(traces: Mapping[str, pd.DataFrame]) -> Figure:
    """Sheath (solid) and catheter (dashed) length against the rig clock, one colour per trace;
    growth stalls shaded."""
    fig = Figure(figsize=(9, 4.5))
    ax = fig.add_subplot(1, 1, 1)
    for k, (name, trace) in enumerate(traces.items()):
        colour = f"C{k}"
        t = trace["t_s"].to_numpy(float)
        ax.plot(t, trace["sheath_length_mm"], color=colour, lw=1.2, label=f"{name}: sheath")
        ax.plot(t, trace["catheter_length_mm"], color=colour, lw=0.8, ls="--",
                label=f"{name}: catheter")
        stalled = trace["growth_stall"].to_numpy(bool)
        if stalled.any():
            ax.fill_between(t, 0, 1, where=stalled, transform=ax.get_xaxis_transform(),
                            color=colour, alpha=0.15, lw=0, label=f"{name}: growth stall")
    ax.set_xlabel("rig clock (s)")
    ax.set_ylabel("length beyond the base (mm)")
    ax.set_title("growth duty cycles on the twin")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    return fig
