"""Quick check that the curvature sweep separates the models, and how far the twin is from CC.

    .venv/bin/python datasets/curvature_sweep/model_check.py

Fits each paper model's free parameters to ``curvature_per_m`` by scipy least squares (log-scaled
parameters, K1/K2 have none), prints the mean absolute curvature error of each (the figure of the
paper's Table II) against the measured and the true curvature, and the best-fit CC arc's tip error
over the workspace as a percentage of length (from the twin's centreline).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from mammobot_oc.identification.datasets import load_curvature_dataset
from mammobot_oc.models import get_model
from mammobot_oc.twin import Twin, load_twin_params
from mammobot_oc.twin.ccfit import cc_points

HERE = Path(__file__).resolve().parent


def fit_models(ds, names=("K1", "K2", "M1", "M2", "M3")):
    """Mean absolute error (1/m) of each model after fitting, against measured and true curvature."""
    out = {}
    true = ds.frame["true_curvature_per_m"].to_numpy(float)
    for name in names:
        model = get_model(name, ds.robot)
        extra = dict(delta_s=ds.delta_s) if model.has_delta_s else {}

        def predict(log_p):
            return model.curvature(ds.l, ds.l_t0, ds.P, params=np.exp(log_p), **extra)

        if model.free:
            x0 = np.log(np.array([1e-4 if n == "EI_c" else 1e9 if n == "E_c" else 1e9
                                  for n in model.free]))
            fit = least_squares(lambda lp: predict(lp) - ds.kappa, x0, x_scale=1.0, method="lm")
            values = np.exp(fit.x)
        else:
            values = np.array([])
        pred = predict(np.log(values)) if model.free else model.curvature(ds.l, ds.l_t0, ds.P, **extra)
        out[name] = (float(np.mean(np.abs(pred - ds.kappa))), float(np.mean(np.abs(pred - true))),
                     dict(zip(model.free, values)))
    return out


def cc_shape_error(lengths_mm=(20, 30, 40, 50, 60, 70, 80, 90, 100), disp_mm=(1, 2, 3, 4, 5),
                   pressures=(3675.0, 33675.0)):
    """Tip error of the best-fit CC arc of the twin's centreline, % of length: (mean, max) per length.

    The arc is fitted to the whole centreline (``TwinState.curvature_fit``) in the bending plane;
    the twin is posed through loading from a relaxed tendon, base misalignment removed so that the
    figure measures the shape alone.
    """
    params = load_twin_params().with_values({"mount.base_tilt": 0.0, "mount.base_roll": 0.0})
    twin = Twin(params)
    table = {}
    for L_mm in lengths_mm:
        errs = []
        for P in pressures:
            twin.reset()
            for d in np.arange(0.0, max(disp_mm) + 1e-9, 0.5):
                st = twin.pose(L_mm * 1e-3, d * 1e-3, P)
                if min(abs(d - x) for x in disp_mm) < 1e-9:
                    cx, cy = cc_points(st.catheter_arclength[-1:], st.curvature_fit)
                    tip = st.catheter_tip
                    errs.append(float(np.hypot(tip[0] - cx[0], tip[1] - cy[0]))
                                / st.catheter_length * 100.0)
        table[L_mm] = (float(np.mean(errs)), float(np.max(errs)))
    return table


def twin_effects():
    """Hysteresis (deg), pressure reduction of bending (%) and tendon-stretch share (%) per length."""
    params = load_twin_params()
    rows = {}
    for L in (0.03, 0.06, 0.1):
        twin = Twin(params)
        twin.reset()
        up = np.linspace(0.0, 5e-3, 21)
        a_up = np.array([twin.pose(L, d, 20e3).tip_angle for d in up])
        a_down = np.array([twin.pose(L, d, 20e3).tip_angle for d in up[::-1]])[::-1]
        kappa = []
        for P in (3675.0, 33675.0):
            twin.reset()
            for d in np.linspace(0.0, 3e-3, 7):
                st = twin.pose(L, d, P)
            kappa.append(st.curvature_fit)
        twin.reset()
        for d in np.linspace(0.0, 5e-3, 11):
            st = twin.pose(L, d, 20e3)
        t = params.tendon
        stretch = st.tendon_tension * (t.path_length / t.EA + t.drive_compliance)
        rows[L] = (float(np.degrees(np.max(np.abs(a_up - a_down)))),
                   100.0 * (1.0 - kappa[1] / kappa[0]), 100.0 * stretch / 5e-3)
    return rows


def main() -> int:
    ds = load_curvature_dataset(HERE / "curvature_sweep.csv")
    print(f"{ds.source}: {len(ds)} rows")
    print(f"{'model':6s} {'MAE vs measured':>16s} {'MAE vs true':>12s}  fitted")
    for name, (mae, mae_true, values) in fit_models(ds).items():
        vals = ", ".join(f"{k} = {v:.4g}" for k, v in values.items())
        print(f"{name:6s} {mae:16.2f} {mae_true:12.2f}  {vals}")
    print("best-fit CC arc, tip error as % of length (mean, max over 1-5 mm pull, 4/34 kPa):")
    for L_mm, (mean, mx) in cc_shape_error().items():
        print(f"  l = {L_mm:3d} mm: mean {mean:5.2f} %, max {mx:5.2f} %")
    print("twin effects: tip-angle hysteresis over 0-5-0 mm at 20 kPa; bending reduction 4 -> 34 kPa "
          "at 3 mm; share of 5 mm travel taken by tendon stretch")
    for L, (hyst, reduction, share) in twin_effects().items():
        print(f"  l = {L * 1e3:3.0f} mm: hysteresis {hyst:4.1f} deg, reduction {reduction:4.1f} %, "
              f"stretch {share:4.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
