"""Figures of the curvature sweep and of the twin's hysteresis (PNG, into ``figures/``).

    .venv/bin/python datasets/curvature_sweep/figures.py [--out DIR]

- ``curvature_vs_displacement.png``: measured (points) and true (lines) curvature over the tendon
  displacement, one colour per everted length, both pressures (first repeat, up and down);
- ``curvature_vs_length.png``: curvature over the everted length at 1-5 mm of pull (loading);
- ``hysteresis_loop.png``: the twin's tip angle over a loading/unloading cycle at 60 mm, with the
  shipped friction, more friction, and none (no loop), and through the drive's backlash;
- ``cc_shape.png``: the twin's centreline against its best-fit constant-curvature arc.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from mammobot_oc.twin import ActuatorPositions, Twin, load_twin_params  # noqa: E402
from mammobot_oc.twin.ccfit import cc_points  # noqa: E402

HERE = Path(__file__).resolve().parent


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def curvature_vs_displacement(frame: pd.DataFrame, out: Path) -> Path:
    pressures = sorted(frame["pressure_kpa_gauge"].unique())
    lengths = sorted(frame["length_mm"].unique())
    colours = plt.cm.viridis(np.linspace(0, 1, len(lengths)))
    fig, axes = plt.subplots(1, len(pressures), figsize=(11, 4.2), sharey=True)
    for ax, P in zip(axes, pressures):
        for colour, L in zip(colours, lengths):
            sel = frame[(frame.pressure_kpa_gauge == P) & (frame.length_mm == L) & (frame.repeat == 0)]
            for sweep, marker in (("up", "o"), ("down", "v")):
                part = sel[sel.sweep == sweep]
                ax.plot(part.tendon_disp_mm, part.curvature_per_m, marker, ms=3, color=colour,
                        mfc=colour if sweep == "up" else "none")
                ax.plot(part.tendon_disp_mm, part.true_curvature_per_m, "-", lw=0.8, color=colour)
            ax.plot([], [], "-o", color=colour, ms=3, label=f"{L:.0f} mm")
        ax.set_title(f"{P:.3f} kPa gauge ({P + 101.325:.0f} kPa abs)")
        ax.set_xlabel("tendon displacement at the drive [mm]")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("curvature (CC inverse of the tip) [1/m]")
    axes[-1].legend(title="length", fontsize=7, ncol=2)
    fig.suptitle("Twin curvature sweep: measured (o up, v down), true (lines)")
    return _save(fig, out / "curvature_vs_displacement.png")


def curvature_vs_length(frame: pd.DataFrame, out: Path) -> Path:
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    up = frame[frame.sweep == "up"]
    colours = plt.cm.plasma(np.linspace(0, 0.85, 5))
    for colour, d in zip(colours, (1.0, 2.0, 3.0, 4.0, 5.0)):
        for P, style in zip(sorted(up.pressure_kpa_gauge.unique()), ("-", "--")):
            sel = up[(up.tendon_disp_mm == d) & (up.pressure_kpa_gauge == P)]
            mean = sel.groupby("length_mm").curvature_per_m.mean()
            ax.plot(mean.index, mean.values, style, marker="o", ms=3, color=colour,
                    label=f"{d:.0f} mm, {P:.1f} kPa")
    ax.set_xlabel("everted length [mm]")
    ax.set_ylabel("measured curvature [1/m]")
    ax.set_title("Curvature over length (loading, mean of 3 repeats)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6, ncol=2)
    return _save(fig, out / "curvature_vs_length.png")


def hysteresis_loop(out: Path) -> Path:
    base = load_twin_params()
    disp = np.r_[np.linspace(0, 5e-3, 51), np.linspace(5e-3, 0, 51)[1:]]
    fig, ax = plt.subplots(figsize=(6.5, 4.4))
    for mu, style in ((0.0, "k-"), (base.tendon.mu, "C0-"), (0.15, "C3-")):
        twin = Twin(base.with_value("tendon.mu", mu))
        twin.reset()
        angle = [np.degrees(twin.pose(0.06, d, 20e3).tip_angle) for d in disp]
        ax.plot(disp * 1e3, angle, style, lw=1.2, label=f"mu = {mu:g} (pose)")
    twin = Twin(base)
    twin.reset()
    per_rad = base.drive.tendon_per_rad
    twin.pose(0.06, 0.0, 20e3)               # then hold the matching insertion and feed angles
    hold = dict(insert=0.06 / base.drive.insert_per_rad,
                channel=0.06 / base.axial.feed_ratio / base.drive.channel_per_rad)
    angle = [np.degrees(twin.step(ActuatorPositions(tendon=d / per_rad, **hold), 20e3,
                                  0.2).tip_angle) for d in disp]
    ax.plot(disp * 1e3, angle, "C2--", lw=1.0,
            label=f"mu = {base.tendon.mu:g} + backlash {base.tendon.backlash * 1e3:g} mm (step)")
    ax.set_xlabel("tendon displacement command [mm]")
    ax.set_ylabel("tip angle [deg]")
    ax.set_title("Loading/unloading at l = 60 mm, 20 kPa gauge")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, out / "hysteresis_loop.png")


def cc_shape(out: Path) -> Path:
    params = load_twin_params().with_values({"mount.base_tilt": 0.0, "mount.base_roll": 0.0})
    fig, ax = plt.subplots(figsize=(8.5, 5.0))
    for L, colour in ((0.03, "C0"), (0.06, "C1"), (0.1, "C2")):
        twin = Twin(params)
        twin.reset()
        for d in np.linspace(0, 4e-3, 9):
            st = twin.pose(L, d, 20e3)
        c = st.catheter_centreline * 1e3
        ax.plot(c[:, 0], c[:, 1], "-", color=colour, lw=2, label=f"twin, l = {L * 1e3:.0f} mm")
        x, y = cc_points(st.catheter_arclength, st.curvature_fit)
        err = np.hypot(x[-1] - st.catheter_centreline[-1, 0], y[-1] - st.catheter_centreline[-1, 1])
        ax.plot(x * 1e3, y * 1e3, "--", color=colour, lw=1,
                label=f"best CC arc (tip error {100 * err / L:.1f} % of l)")
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title("Twin shape vs best-fit CC arc (4 mm pull, 20 kPa)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.02, 0.5))
    return _save(fig, out / "cc_shape.png")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(HERE / "figures"), help="output folder")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    frame = pd.read_csv(HERE / "curvature_sweep.csv")
    for path in (curvature_vs_displacement(frame, out), curvature_vs_length(frame, out),
                 hysteresis_loop(out), cc_shape(out)):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
