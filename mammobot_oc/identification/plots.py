"""Fig. 5 of the paper for any dataset: each model's curvature against the data, plus residuals.

Top row: one panel per everted length (up to four, chosen across the range), curvature against
tendon displacement; data as markers (one marker per pressure level), each fitted model as a line
at each pressure level. Bottom row: residuals (model - data) against tendon displacement, their
distribution per model, and their mean per everted length. Matplotlib with the Agg backend; values at the edge in mm, kPa and 1/m.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..models import get_model  # noqa: E402
from .datasets import CurvatureDataset  # noqa: E402

__all__ = ["plot_fig5"]

_MAX_LENGTH_PANELS = 4
_MAX_PRESSURE_LINES = 3
_LINESTYLES = ("-", "--", ":")
_MARKERS = ("o", "s", "^")


def _pick(values: np.ndarray, k: int) -> np.ndarray:
    unique = np.unique(np.round(values, 6))
    if unique.size <= k:
        return unique
    return unique[np.unique(np.linspace(0, unique.size - 1, k).round().astype(int))]


def _near(values: np.ndarray, centre: float, all_levels: np.ndarray) -> np.ndarray:
    """Rows whose value is nearer to ``centre`` than to any other of the plotted levels."""
    nearest = all_levels[np.argmin(np.abs(values[:, None] - all_levels[None, :]), axis=1)]
    return nearest == centre


def plot_fig5(dataset: CurvatureDataset, results, path: str | Path, models=None) -> Path:
    """Draw the figure for ``results`` (FitResults) on ``dataset`` and save it as PNG.

    ``models`` are the fitted :class:`~mammobot_oc.models.Model` objects in the order of
    ``results``; without them each is rebuilt from the registry by name (default settings, so a
    model fitted with other settings, such as MC's ``consistent:`` key, needs them passed).
    """
    if models is None:
        models = [get_model(r.model, dataset.robot, free=r.names) for r in results]
    if len(models) != len(results):
        raise ValueError(f"plot_fig5: {len(models)} models for {len(results)} results")
    path = Path(path)
    frame = dataset.frame
    length_mm = frame["length_mm"].to_numpy(float)
    disp_mm = frame["tendon_disp_mm"].to_numpy(float)
    p_kpa = frame["pressure_kpa_gauge"].to_numpy(float)
    kappa = dataset.kappa
    lengths = _pick(length_mm, _MAX_LENGTH_PANELS)
    pressures = _pick(p_kpa, _MAX_PRESSURE_LINES)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]

    fig, axes = plt.subplots(2, max(len(lengths), 2), figsize=(4.2 * max(len(lengths), 2), 8.0),
                             squeeze=False)
    ylim = (min(kappa.min(), 0.0) - 0.15 * np.ptp(kappa), kappa.max() + 0.25 * np.ptp(kappa) + 1e-9)
    for col, L in enumerate(lengths):
        ax = axes[0, col]
        at_length = _near(length_mm, L, lengths)
        for k, P in enumerate(pressures):
            rows = at_length & _near(p_kpa, P, pressures)
            if not rows.any():
                continue
            ax.plot(disp_mm[rows], kappa[rows], _MARKERS[k], color="k", mfc="none", ms=5,
                    label=f"data, {P:g} kPa" if col == 0 else None)
            grid_mm = np.linspace(0.0, disp_mm[rows].max(), 60)
            delta_s = (float(np.mean(dataset.delta_s[rows])) if dataset.has_delta_s else 0.0)
            for j, (r, model) in enumerate(zip(results, models)):
                pred = model.curvature(L * 1e-3, (L - grid_mm) * 1e-3, P * 1e3, delta_s,
                                       params=r.values if r.names else None)
                ax.plot(grid_mm, pred, _LINESTYLES[k], color=colours[j % len(colours)], lw=1.2,
                        label=r.label if (col == 0 and k == 0) else None)
        ax.set_ylim(*ylim)
        ax.set_title(f"l = {L:g} mm")
        ax.set_xlabel("tendon displacement [mm]")
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("curvature [1/m]")
    axes[0, 0].legend(fontsize=7, loc="upper left")
    for col in range(len(lengths), axes.shape[1]):
        axes[0, col].axis("off")

    ax = axes[1, 0]
    for j, r in enumerate(results):
        ax.plot(disp_mm, r.residuals, ".", ms=3, color=colours[j % len(colours)], label=r.label)
    ax.set_yscale("symlog", linthresh=1.0)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("tendon displacement [mm]")
    ax.set_ylabel("residual, model - data [1/m]")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    ax = axes[1, 1]
    ax.boxplot([r.residuals for r in results], showfliers=False)
    ax.set_xticks(range(1, len(results) + 1), [r.label for r in results], rotation=30)
    ax.set_yscale("symlog", linthresh=1.0)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_ylabel("residual [1/m]")
    ax.set_title("MAE [1/m]: " + ", ".join(f"{r.label} {r.mae:.2f}" for r in results), fontsize=7)
    ax.grid(alpha=0.3)
    if axes.shape[1] > 2:
        # mean residual per everted length: a model with the wrong length scaling shows a trend
        ax = axes[1, 2]
        levels = np.unique(np.round(length_mm, 6))
        for j, r in enumerate(results):
            means = [np.mean(r.residuals[np.round(length_mm, 6) == L]) for L in levels]
            ax.plot(levels, means, "o-", ms=3, color=colours[j % len(colours)], label=r.label)
        ax.set_yscale("symlog", linthresh=1.0)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xlabel("everted length [mm]")
        ax.set_ylabel("mean residual [1/m]")
        ax.grid(alpha=0.3)
    for col in range(3, axes.shape[1]):
        axes[1, col].axis("off")
    fig.suptitle(f"Fig. 5 reproduced on {dataset.name}: models (lines, one style per pressure) "
                 f"against data (markers)", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
