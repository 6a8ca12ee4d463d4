"""The phantom protocol (a Y duct, waypoints, retraction to the bifurcation), path waypoints in
the runner, and the switching law's tendon offset carried along a path. Stand-in rig of
tests/control_problems.py; the twin runs are in the issue's note."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from control_problems import ModelRig, wrong_plant
from mammobot_oc.control import (ControlError, ControlModel, Reference, SwitchingController,
                                 SwitchingSettings, cc_config, run)
from mammobot_oc.experiments import load_protocols
from mammobot_oc.experiments.figures import fig_phantom
from mammobot_oc.experiments.run import phantom_penetrations

#: geometry is exact arithmetic on mm values
GEOMETRY_ATOL_M = 1e-12
#: reachability margin kept from the ends of the default rig's tendon range (m)
TENDON_MARGIN_M = 0.5e-3


@pytest.fixture(scope="module")
def m2() -> ControlModel:
    return ControlModel.fit_dataset("M2")


@pytest.fixture(scope="module")
def phantom():
    return load_protocols().phantom


def test_duct_is_the_union_of_the_branches_lumens(phantom):
    assert phantom.names == ("A", "B")
    for b in phantom.names:
        line = phantom.centreline_m(b)
        np.testing.assert_allclose(phantom.wall_distance_m(line), -phantom.half_width,
                                   atol=GEOMETRY_ATOL_M)
    # beyond A's end along its last segment: outside the duct
    a = phantom.centreline_m("A")
    beyond = a[-1] + (a[-1] - a[-2]) / np.linalg.norm(a[-1] - a[-2]) * (phantom.half_width + 1e-3)
    np.testing.assert_allclose(phantom.wall_distance_m(beyond), 1e-3, atol=1e-9)
    # the crotch between the branches is wall: a point midway between both ends, 3/4 of the way
    crotch = 0.5 * (phantom.centreline_m("A")[-1] + phantom.centreline_m("B")[-1])
    assert phantom.penetration_m(crotch)[0] > 0
    # a tip 0.2 mm inside the wall still touches it with its body (tip radius 0.6 mm)
    b = phantom.centreline_m("B")
    t = (b[-1] - b[-2]) / np.linalg.norm(b[-1] - b[-2])
    mid = 0.5 * (b[-1] + b[-2])
    side = mid + np.array([-t[1], t[0]]) * (phantom.half_width - 0.2e-3)
    np.testing.assert_allclose(phantom.penetration_m(side, "B"), phantom.tip_radius - 0.2e-3,
                               atol=1e-9)


def test_reference_enters_a_retracts_to_the_bifurcation_and_enters_b(phantom):
    ref = phantom.reference()
    ends = phantom.ends()
    assert list(ends) == ["A", "B"] and ends["B"] == len(ref) - 1
    # only the branch ends converge; every other point is a waypoint
    assert [i for i, t in enumerate(ref.pass_tolerance) if t == 0.0] == list(ends.values())
    assert all(t == phantom.pass_tolerance for i, t in enumerate(ref.pass_tolerance)
               if i not in ends.values())
    back = [i for i, g in enumerate(ref.groups) if g == "A back"]
    assert back and back[0] == ends["A"] + 1
    np.testing.assert_allclose(ref.points[back[-1], :2], phantom.bifurcation_m,
                               atol=GEOMETRY_ATOL_M)
    # the way back runs on A's centreline, back_spacing apart, toward the bifurcation
    back_pts = ref.points[back, :2]
    np.testing.assert_allclose(phantom.wall_distance_m(back_pts, "A"), -phantom.half_width,
                               atol=1e-9)
    steps = np.hypot(*np.diff(np.vstack([ref.points[ends["A"], :2], back_pts]), axis=0).T)
    assert np.all(steps <= phantom.back_spacing + 1e-9)
    assert np.all(np.diff(np.hypot(*(back_pts - phantom.bifurcation_m).T)) < 0)
    # no homing between the branches; with between: home, B starts from the retracted robot
    assert not any(ref.starts_from_home(i) for i in range(1, len(ref)))
    homed = dataclasses.replace(phantom, between="home").reference()
    assert homed.starts_from_home(homed.groups.index("B"))
    assert "A back" not in homed.groups


def test_every_reference_point_is_in_the_default_rigs_reach(phantom, m2):
    """Each point's tendon travel (the identified M2's inverse) inside the sim rig's range."""
    from mammobot_oc.hardware.config import load_rig_config
    from mammobot_oc.hardware.duty_cycle import actuator_limits
    from mammobot_oc.resources import path as resource
    lim = actuator_limits(load_rig_config(resource("hardware/rig.yaml")))   # sim.yaml's hardware
    pts = phantom.reference().points
    for x, y, _ in pts:
        l, kappa = cc_config(float(x), float(y))
        assert lim.catheter_length_range_m[0] <= l <= lim.catheter_length_range_m[1]
        d = m2.tendon_displacement(l, kappa)
        assert lim.tendon_range_m[0] - TENDON_MARGIN_M <= d <= lim.tendon_range_m[1] - TENDON_MARGIN_M
    # and inside the duct
    assert np.all(phantom.wall_distance_m(pts) <= -phantom.half_width + GEOMETRY_ATOL_M)


def test_reference_rejects_bad_pass_tolerances():
    with pytest.raises(ControlError, match="pass_tolerance"):
        Reference([[0.0, 0.02], [0.0, 0.03]], pass_tolerance=(0.001,))
    with pytest.raises(ControlError, match="pass_tolerance"):
        Reference([[0.0, 0.02]], pass_tolerance=(-0.001,))


def test_a_waypoint_is_passed_and_the_path_end_converges(m2):
    pts = np.array([[0.0, 30.0], [2.0, 40.0], [6.0, 50.0]]) * 1e-3
    ref = Reference(pts, home_each=False, pass_tolerance=(2e-3, 2e-3, 0.0))
    r = run(ModelRig(m2, seed=0), SwitchingController(m2), ref)
    assert [o.reason for o in r.outcomes] == ["passed", "passed", "converged"]
    assert r.n_converged == 3
    assert all(o.error < 2e-3 for o in r.outcomes[:2])
    strict = run(ModelRig(m2, seed=0), SwitchingController(m2), Reference.trajectory(pts))
    assert [o.reason for o in strict.outcomes] == ["converged"] * 3
    assert r.cycles < strict.cycles


def test_the_tendon_correction_is_carried_along_a_path(m2):
    """On a model that is wrong, the bare model value of the next waypoint undoes what the
    proportional stage corrected; carried, the deflection moves from the corrected tendon."""
    pts = np.array([[4.0, 40.0], [7.0, 44.0], [10.5, 47.5]]) * 1e-3
    ref = Reference(pts, home_each=False, pass_tolerance=(1.5e-3, 1.5e-3, 0.0))
    runs = {}
    for carry in (False, True):
        ctl = SwitchingController(m2, SwitchingSettings(carry_offset=carry))
        rows = []
        run(ModelRig(wrong_plant(m2, 1.3), seed=1), ctl, ref, on_cycle=rows.append)
        runs[carry] = pd.DataFrame(rows)
    for carry, c in runs.items():
        later = c[(c["target"] > 0) & (c["mode"] != "end")]
        offset = later["info_d_offset_m"].to_numpy(float)
        offset = offset[np.isfinite(offset)]          # an alignment cycle logs none
        assert len(offset)
        if carry:
            assert np.all(np.abs(offset) > 0)
        else:
            np.testing.assert_array_equal(offset, 0.0)
    # the overshoot past the later waypoints (truth, lateral) is smaller with the carried offset
    def overshoot(c):
        later = c[(c["target"] > 0) & (c["mode"] != "end")]
        return float(np.max(later["truth_catheter_x_mm"] - later["target_x_mm"]))
    assert overshoot(runs[True]) < overshoot(runs[False])


def test_from_the_retracted_start_no_offset_is_carried(m2):
    ctl = SwitchingController(m2, SwitchingSettings(carry_offset=True))
    rig = ModelRig(wrong_plant(m2, 1.3), seed=1)
    run(rig, ctl, Reference.targets(np.array([[6.0, 45.0], [8.0, 50.0]]) * 1e-3))
    ctl.reset(rig.home(), rig.limits)
    assert ctl._offset == 0.0


def test_penetrations_and_figure_of_a_phantom_run(phantom, m2):
    ref = phantom.reference()
    ref = ref.subset(phantom.ends()["A"] + 1)
    rows = []
    run(ModelRig(m2, seed=0), SwitchingController(m2), ref, on_cycle=rows.append)
    cycles = pd.DataFrame(rows)
    from control_problems import LIMITS
    pen = phantom_penetrations(cycles, phantom, ref.groups, LIMITS)
    assert set(pen) == {"A", "total"}
    assert pen["A"]["reached"] and pen["total"]["reached"] == ["A"]
    assert pen["total"]["bound_cycles"] > 0 and pen["A"]["cycles"] >= pen["total"]["bound_cycles"]
    # a path pushed 5 mm sideways is counted outside
    moved = cycles.assign(truth_catheter_x_mm=cycles["truth_catheter_x_mm"] + 6.0)
    assert phantom_penetrations(moved, phantom, ref.groups)["A"]["max_depth_mm"] > 1.0
    fig = fig_phantom({"controller": "switching", "_groups": ref.groups}, cycles, phantom, pen)
    labels = [line.get_label() for line in fig.get_axes()[0].get_lines()]
    assert any(label.startswith("A:") for label in labels)
    assert "reference points" in labels


def _synthetic_log(errors_by_target, mode="proportional"):
    rows = []
    for target, errors in enumerate(errors_by_target):
        for n, (m, e) in enumerate(errors):
            rows.append({"target": target, "target_cycle": n, "mode": m, "error_mm": e})
        rows.append({"target": target, "target_cycle": len(errors), "mode": "end",
                     "error_mm": errors[-1][1]})
    return pd.DataFrame(rows)


def test_stage_stats_measure_the_proportional_stages_pace():
    from mammobot_oc.experiments.metrics import chattiest_target, stage_stats
    k_p = 0.14
    ideal = [("insert", 9.0)] + [("proportional", 5.0 * (1 - k_p) ** i) for i in range(17)]
    slow = [("deflect", 6.0), ("proportional", 5.0), ("deflect", 4.0), ("proportional", 3.9),
            ("deflect", 3.8), ("proportional", 3.0 * 0.5 ** 0.5)]
    stats = stage_stats(_synthetic_log([ideal, slow]), k_p=k_p)
    assert stats["cycles_by_mode"] == {"proportional": 20, "insert": 1, "deflect": 3}
    p = stats["proportional"]
    assert p["cycles"] == 20
    np.testing.assert_allclose(p["median_contraction"], 1 - k_p, rtol=1e-12)
    # ln(0.5 / 5) / ln(0.86) = 15.27 -> 16 cycles for each target that entered the stage at 5 mm
    assert p["ideal_cycles"] == 16 + 16
    # the first observation within 1 mm: cycle 12 of the first target (5 * 0.86^11 = 0.95 mm)
    # plus the whole second target, which never got there (6 cycles)
    assert stats["first_within_mm"]["1"] == 12 + 6
    assert chattiest_target(_synthetic_log([ideal, slow])) == 1


def test_comparison_figure_has_one_series_per_controller():
    from mammobot_oc.experiments.figures import fig_compare
    targets = [{"converged": c, "cycles": n, "error_mm": e, "truth_error_mm": e}
               for c, n, e in ((True, 50, 0.4), (False, 300, 4.4))]
    fig = fig_compare({"switching": {"targets": targets},
                       "open-loop-mechanics": {"targets": targets[::-1]}})
    labels = [line.get_label() for line in fig.get_axes()[0].get_lines()
              if not line.get_label().startswith("_")]
    assert labels == ["switching: 1/2 converged", "open-loop-mechanics: 1/2 converged"]
    assert fig.get_axes()[0].get_yscale() == "log"
