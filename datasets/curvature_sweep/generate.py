"""Regenerate the curvature sweep (the twin's equivalent of the paper's Fig. 5 data), byte for byte.

    .venv/bin/python datasets/curvature_sweep/generate.py            # writes curvature_sweep.csv/.yaml
    .venv/bin/python datasets/curvature_sweep/generate.py --out DIR  # elsewhere (the tests use this)

Protocol (as the rig would run it): for each pressure set-point (105 and 135 kPa absolute) and each
everted length (20-100 mm), reset the twin, grow the sheath and insert the catheter to the length at
the high pressure, settle at the measurement pressure, then sweep the tendon up 0-5 mm and back down
in 0.5 mm steps, three times without resetting (the friction and backlash memories carry over).
Every command goes through the twin's actuators (``DriveParams``: servo angles), so backlash, slip
and friction act as on the rig. At each point the catheter tip is "measured" with Gaussian noise
(``TIP_NOISE_SD`` per axis, a stereo-triangulation repeatability assumption) and the curvature is
taken from the noisy tip by the CC inverse (``mammobot_oc.models.cc_inverse``); the ground truth is
written beside it. Deterministic: the only randomness is ``numpy.random.default_rng(seed)``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from mammobot_oc.identification.datasets import save_curvature_dataset
from mammobot_oc.models import cc_inverse_function
from mammobot_oc.params import RobotParams, kpa_abs_to_pa_gauge
from mammobot_oc.twin import TWIN_VERSION, ActuatorPositions, Twin, load_twin_params

__all__ = ["generate", "SEED", "LENGTHS_MM", "PRESSURES_KPA_ABS", "DISPLACEMENTS_MM", "REPEATS",
           "TIP_NOISE_SD", "robot_geometry"]

HERE = Path(__file__).resolve().parent
NAME = "curvature_sweep"
SEED = 1
LENGTHS_MM = tuple(range(20, 101, 10))
PRESSURES_KPA_ABS = (105.0, 135.0)
DISPLACEMENTS_MM = tuple(np.round(np.arange(0.0, 5.0001, 0.5), 2))
REPEATS = 3
#: Measurement noise of the tip, per axis (m): stereo triangulation repeatability (assumption; the
#: paper's 1.26 mm RMS against the EM tracker is accuracy, mostly a registration bias).
TIP_NOISE_SD = 0.2e-3
#: Settling time per tendon step and after growth (s).
STEP_DT = 0.5
GROWTH_PRESSURE_KPA_ABS = 135.0

_CC_INVERSE = cc_inverse_function()


def robot_geometry(params) -> RobotParams:
    """The fixed geometry the paper's models are fitted with, consistent with the twin's catheter.

    ``r_c``, ``t``, ``r_t``, ``r_s`` are the twin's; ``r_o`` is the twin's tendon lever arm in the
    notched section (the offset K2 means); eq. (3) would give 2 r_c - 1.5 t - r_t = 0.925 mm.
    """
    return RobotParams().replace(r_c=params.catheter.r_c, t=params.catheter.t,
                                 r_t=params.tendon.r_t, r_s=params.sheath.r_s,
                                 r_o=params.catheter.lever_notched)


def _sweep_sequence():
    up = list(DISPLACEMENTS_MM)
    down = up[::-1][1:]
    return [("up", d) for d in up] + [("down", d) for d in down]


def _run(seed: int, progress: bool):
    params = load_twin_params()
    drive = params.drive
    rng = np.random.default_rng(seed)
    twin = Twin(params, seed=seed)
    rows = []
    p_grow = kpa_abs_to_pa_gauge(GROWTH_PRESSURE_KPA_ABS)
    for p_abs in PRESSURES_KPA_ABS:
        pressure = kpa_abs_to_pa_gauge(p_abs)
        for length_mm in LENGTHS_MM:
            if progress:
                print(f"  {p_abs:.0f} kPa abs, l = {length_mm} mm", file=sys.stderr, flush=True)
            twin.reset()
            length = length_mm * 1e-3
            insert = length / drive.insert_per_rad
            channel = length / (params.axial.feed_ratio * drive.channel_per_rad)
            grow_time = length / (params.axial.growth_rate * (p_grow - params.axial.p_threshold))
            twin.step(ActuatorPositions(insert, 0.0, channel), p_grow, grow_time + 1.0)
            twin.step(ActuatorPositions(insert, 0.0, channel), pressure, 1.0)
            for repeat in range(REPEATS):
                for sweep, disp_mm in _sweep_sequence():
                    tendon = disp_mm * 1e-3 / drive.tendon_per_rad
                    st = twin.step(ActuatorPositions(insert, tendon, channel), pressure, STEP_DT)
                    true = st.catheter_tip
                    measured = true + rng.normal(0.0, TIP_NOISE_SD, 3)
                    _, k_meas, _ = _CC_INVERSE(measured[0], measured[1])
                    _, k_true, _ = _CC_INVERSE(true[0], true[1])
                    delta_s = st.delta_s + rng.normal(0.0, np.sqrt(2.0) * TIP_NOISE_SD)
                    rows.append({
                        "length_mm": float(length_mm),
                        "tendon_disp_mm": float(disp_mm),
                        "pressure_kpa_gauge": round(pressure * 1e-3, 3),
                        "curvature_per_m": round(float(k_meas), 4),
                        "delta_s_mm": round(delta_s * 1e3, 4),
                        "tip_x_mm": round(measured[0] * 1e3, 4),
                        "tip_y_mm": round(measured[1] * 1e3, 4),
                        "tip_z_mm": round(measured[2] * 1e3, 4),
                        "sweep": sweep,
                        "repeat": repeat,
                        "true_curvature_per_m": round(float(k_true), 4),
                        "true_tip_x_mm": round(true[0] * 1e3, 4),
                        "true_tip_y_mm": round(true[1] * 1e3, 4),
                        "true_tip_z_mm": round(true[2] * 1e3, 4),
                        "true_length_mm": round(st.catheter_length * 1e3, 4),
                        "true_fit_curvature_per_m": round(st.curvature_fit, 4),
                        "true_tip_angle_deg": round(float(np.degrees(st.tip_angle)), 4),
                        "true_tension_n": round(st.tendon_tension, 4),
                    })
    return params, pd.DataFrame(rows)


EXTRA_COLUMNS = {
    "tip_z_mm": {"unit": "mm", "description": "measured tip, out of the bending plane (robot frame)"},
    "true_tip_z_mm": {"unit": "mm", "description": "ground-truth tip, out of plane (droop, tilt)"},
    "true_length_mm": {"unit": "mm",
                       "description": "ground-truth catheter length (the command minus insertion slip)"},
    "true_fit_curvature_per_m": {"unit": "1/m", "description":
                                 "curvature of the best CC fit of the twin's whole centreline"},
    "true_tip_angle_deg": {"unit": "deg", "description": "ground-truth tip tangent angle in the "
                                                         "bending plane"},
    "true_tension_n": {"unit": "N", "description": "ground-truth tendon tension at the drive"},
}


def generate(out_dir: str | Path = HERE, seed: int = SEED, progress: bool = False) -> Path:
    """Write ``curvature_sweep.csv`` and ``.yaml`` into ``out_dir``; return the CSV path."""
    params, frame = _run(seed, progress)
    source = {
        "generator": "datasets/curvature_sweep/generate.py",
        "command": ".venv/bin/python datasets/curvature_sweep/generate.py",
        "seed": int(seed),
        "twin_version": TWIN_VERSION,
        "tip_noise_sd": f"{TIP_NOISE_SD * 1e3:g} mm per axis",
        "twin_params": params.to_dict(),
    }
    protocol = {
        "pressures_kpa_abs": list(PRESSURES_KPA_ABS),
        "lengths_mm": list(LENGTHS_MM),
        "tendon_disp_mm": [float(d) for d in DISPLACEMENTS_MM],
        "repeats": REPEATS,
        "step_dt_s": STEP_DT,
        "description": ("per pressure and length: reset, grow and insert at 135 kPa abs, settle at "
                        "the measurement pressure, then sweep the tendon up and down three times "
                        "through the drives (backlash, slip and friction memory active)"),
    }
    notes = ("curvature_per_m is the CC inverse (mammobot_oc.models.cc_inverse) of the noisy "
             "measured catheter tip; true_curvature_per_m the same of the noise-free tip; "
             "true_fit_curvature_per_m the best CC fit of the whole centreline. length_mm and "
             "tendon_disp_mm are the commanded values a rig records. robot: r_c, t, r_t, r_s are "
             "the twin's catheter geometry; r_o is its tendon lever arm in the notched section "
             "(eq. (3) would give 0.925 mm); the stiffness keys are left to identification.")
    robot = robot_geometry(params).to_dict()
    robot = {k: robot[k] for k in ("r_c", "t", "r_t", "r_s", "r_o")}
    path = Path(out_dir) / f"{NAME}.csv"
    save_curvature_dataset(
        frame, path, name=NAME,
        description=("Synthetic curvature sweep from the mammobot-oc digital twin (Fig. 5 "
                     "equivalent): lengths 20-100 mm, tendon 0-5 mm up and down, 105/135 kPa abs."),
        robot=robot, source=source, extra=EXTRA_COLUMNS, protocol=protocol, notes=notes)
    return path


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 0:           # numpy's generators take non-negative seeds only
        raise argparse.ArgumentTypeError(f"must be 0 or more, got {value}")
    return value


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(HERE), help="output folder (default: this folder)")
    parser.add_argument("--seed", type=_seed, default=SEED, help=f"random seed (default {SEED})")
    args = parser.parse_args(argv)
    path = generate(args.out, args.seed, progress=True)
    print(f"wrote {path} and {path.with_suffix('.yaml')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
