"""The printed paper's inconsistencies, re-checked in every reproduction run (``errata.json``).

The numbering is that of ``docs/models.md`` (errata 1-7, the models) followed by the paper's
other inconsistencies (8: Table IV against the text; 9: labels) and the open point of eq. (19)
that the control layer decides (the chatter of the printed switching law). Each entry holds what
the print says, the numbers this run computed to confirm or refute it (with the library's own
functions, on Table I and on the run's identified values), and what the toolbox does about it.
The chatter counts of eq. (19) are read by the report from the run's ``summary.json`` files.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import yaml

__all__ = ["compute_errata", "write_errata"]


def _m(value: float) -> float:
    return float(value) * 1e3


def _confirmed(holds: bool) -> str:
    return "confirmed" if holds else "NOT confirmed"


def compute_errata(params_file: str | Path) -> list[dict]:
    """The entries of ``errata.json`` (see the module docstring); ``params_file`` is the run's
    identified ``params.yaml``."""
    import casadi as ca

    from ...identification import default_dataset_path, load_curvature_dataset
    from ...models import cc_tip_function, get_model
    from ...models.geometry import cc_inverse_eq17_as_printed, cc_inverse_function
    from ...models.paper import closed_form_13, closed_form_14_corrected, closed_form_14_printed
    from ...params import load_robot_params

    table1 = load_robot_params("paper", warn=False)
    identified = yaml.safe_load(Path(params_file).read_text())
    models = identified.get("models", {})
    geometry = load_curvature_dataset(default_dataset_path()).robot
    out: list[dict] = []

    # 1: (14) does not invert (13), on the identified M1 (its E_c, E_t) and the dataset geometry
    m1 = {k: v["value"] for k, v in models.get("M1", {}).get("parameters", {}).items()}
    E_c, E_t = m1.get("E_c", table1.E_c), m1.get("E_t", table1.E_t)
    g = dict(r_c=geometry.r_c, r_i=geometry.r_i, r_s=geometry.r_s, r_t=geometry.r_t)
    l, l_t0, P = 0.06, 0.058, 19e3
    R = closed_form_13(l, l_t0, P, E_c, E_t, **g)
    printed = closed_form_14_printed(R, l, P, E_c, E_t, **g)
    corrected = closed_form_14_corrected(R, l, P, E_c, E_t, **g)
    toolbox = float(get_model("M1", geometry.replace(E_c=E_c, E_t=E_t)).tendon_length(1 / R, l, P))
    out.append({
        "number": 1, "title": "Eq. (14) does not invert eq. (13)",
        "measured": {"round_trip_printed_pct": 100 * abs(printed - l_t0) / l_t0,
                     "round_trip_corrected_pct": 100 * abs(corrected - l_t0) / l_t0,
                     "round_trip_toolbox_pct": 100 * abs(toolbox - l_t0) / l_t0,
                     "source": "identified M1, l = 60 mm, 2 mm pull, P = 19 kPa gauge"},
        "status": _confirmed(abs(printed - l_t0) / l_t0 > 1e-3),
        "action": "M1's inverse is the energy's stationary point, equal to (14) with + R r_c A "
                  "in the bracket"})

    # 2: (17) mixes its axes
    tip = cc_tip_function()
    l2, kappa2 = 0.06, 20.0
    x, y, _ = (float(v) for v in tip(l2, kappa2))
    l_printed, radius = (float(v) for v in cc_inverse_eq17_as_printed(x, y))
    l_fixed = float(cc_inverse_function()(x, y)[0])
    out.append({
        "number": 2, "title": "Eq. (17) mixes its axes (atan2(y, x) for atan2(x, y))",
        "measured": {"radius_error_pct": 100 * abs(1 / radius - kappa2) / kappa2,
                     "length_error_printed_pct": 100 * abs(l_printed - l2) / l2,
                     "length_error_toolbox_pct": 100 * abs(l_fixed - l2) / l2,
                     "source": "arc of 60 mm at 20 1/m"},
        "status": _confirmed(abs(l_printed - l2) / l2 > 0.5),
        "action": "the inverse CC map uses l = 2 R atan2(x, y) (in a sinc form, straight robot "
                  "included); every controller and metric goes through it"})

    # 3, 4: Table I's geometry
    out.append({
        "number": 3, "title": "Table I's r_o is not eq. (3)",
        "measured": {"r_o_table1_mm": _m(table1.r_o), "r_o_eq3_mm": _m(table1.r_o_eq3)},
        "status": _confirmed(abs(table1.r_o - table1.r_o_eq3) > 1e-6),
        "action": "K2 uses the parameter set's r_o (Table I's, with a warning); the labelled "
                  "extra K2+r_o fits it"})
    out.append({
        "number": 4, "title": "Table I's t leaves no room for the tendon (r_i < r_t)",
        "measured": {"r_i_mm": _m(table1.r_i), "r_t_mm": _m(table1.r_t)},
        "status": _confirmed(table1.r_i < table1.r_t),
        "action": "loading Table I warns; r_i <= 0 is an error"})

    # 5: Table I's stiffnesses leave the tendon powerless (the identification's own sentence)
    authority = table1.tendon_authority_per_m_per_mm()
    m2 = get_model("M2", table1)
    lengths, pressures = np.meshgrid(np.linspace(0.02, 0.1, 5), np.array([4e3, 19e3, 34e3]))
    slope = float(np.max(m2.curvature(lengths, lengths - 1e-3, pressures)
                         - m2.curvature(lengths, lengths, pressures)))
    out.append({
        "number": 5, "title": "Table I's stiffness values, in SI, leave the tendon nearly "
                              "powerless",
        "measured": {"table1_authority_per_m_per_mm": authority,
                     "eq15_max_slope_per_m_per_mm": slope,
                     "note": identified.get("table1_note", "")},
        "status": _confirmed(slope < 1.0),
        "action": "loading Table I warns; the identification fits its own values (Table I "
                  "beside them below)"})

    # 6: M2 does not contain r_o
    m2f = get_model("M2", geometry.replace(E_t=40e9, EI_c=2e-5), free=("r_o", "r_c"))
    sym = [ca.SX.sym(n) for n in ("l", "l_t0", "P")]
    p = ca.SX.sym("p", 2)
    jac = ca.Function("dkappa", [*sym, p], [ca.jacobian(m2f.forward(*sym, p), p)])
    d_r_o, d_r_c = np.array(jac(0.06, 0.058, 19e3, [geometry.r_o, geometry.r_c])).ravel()
    out.append({
        "number": 6, "title": "M2's text says eq. (5) (r_o), its equations use r_c",
        "measured": {"dkappa_dr_o": float(d_r_o), "dkappa_dr_c": float(d_r_c)},
        "status": _confirmed(float(d_r_o) == 0.0),
        "action": "M2 follows (15)-(16) with r_c, since Table II's figures came from those"})

    # 7: bends at zero pull, more with pressure
    kappa0 = [float(v) for v in m2.curvature(0.06, 0.06, np.array([4e3, 34e3]))]
    out.append({
        "number": 7, "title": "The virtual-work models bend at zero tendon pull, more with "
                              "pressure",
        "measured": {"kappa_zero_pull_4kPa_per_m": kappa0[0],
                     "kappa_zero_pull_34kPa_per_m": kappa0[1],
                     "source": "M2 with Table I, l = 60 mm"},
        "status": _confirmed(0 < kappa0[0] < kappa0[1]),
        "action": "reproduced as printed; the consistent model MC (not from the paper) is "
                  "straight at zero pull and is fitted beside them"})

    out.append({
        "number": 8, "title": "Table IV against the text: the square's sigma is 0.24 mm "
                              "(0.46 %)[0.66 %] in the table, (0.66 % arc) in the text",
        "measured": {}, "status": "noted (the print)",
        "action": "the comparison uses the table's values (the report's paper rows)"})
    out.append({
        "number": 9, "title": "Labels: Table I writes ET_c for EI_c; eq. (5) writes L for l",
        "measured": {}, "status": "noted (the print)",
        "action": "EI_c and l throughout"})
    out.append({
        "number": 10, "title": "Eq. (19) leaves the switching law open to chatter (not in "
                               "docs/models.md: the control layer's decision)",
        "measured": {}, "status": "decided (measured beside)",
        "action": "the controller `switching` latches the proportional stage once entered; "
                  "`switching-paper` runs the law as printed"})
    for entry in out:
        entry["measured"] = {k: (float(v) if isinstance(v, (int, float, np.floating))
                                 and not isinstance(v, bool) else v)
                             for k, v in entry["measured"].items()}
        for k, v in entry["measured"].items():
            if isinstance(v, float) and not math.isfinite(v):
                entry["measured"][k] = None
    return out


def write_errata(params_file: str | Path, out: str | Path) -> Path:
    path = Path(out)
    path.write_text(json.dumps(compute_errata(params_file), indent=1) + "\n")
    return path
