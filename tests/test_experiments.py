"""Experiments layer: protocols, metrics (the keys of metrics.json), figures as Figure objects."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from control_problems import ModelRig
from mammobot_oc.control import ControlModel, Reference, SwitchingController, run
from mammobot_oc.experiments import (ExperimentError, chatter_stats, compute_metrics,
                                     load_protocols, targets_from_csv)
from mammobot_oc.experiments.figures import (fig_converged, fig_modes, fig_phantom,
                                             fig_positioning, fig_trajectory)
from mammobot_oc.experiments.run import phantom_penetrations

#: protocol geometry is exact arithmetic on mm values
GEOMETRY_ATOL_MM = 1e-9

METRICS_KEYS = {"experiment", "controller", "rig", "n_targets", "n_converged", "vision", "truth",
                "iterations", "completion_s", "targets"}
FRAME_KEYS = {"mae_mm", "mae_pct_arc", "sigma_mm", "sigma_pct_arc", "norm_err_pct_diag",
              "mean_sheath_catheter_mm"}
TARGET_KEYS = {"x_mm", "y_mm", "converged", "stop_reason", "cycles", "error_mm", "truth_error_mm"}


@pytest.fixture(scope="module")
def protocols():
    return load_protocols()


def test_grid_is_sixteen_targets_over_60_by_20_mm(protocols):
    pts = protocols.grid.points_m() * 1e3
    assert pts.shape == (16, 2)
    np.testing.assert_allclose(pts.max(0) - pts.min(0), [20.0, 60.0], atol=GEOMETRY_ATOL_MM)
    np.testing.assert_allclose(np.hypot(20, 60), protocols.grid.diagonal * 1e3, atol=0.05)
    assert protocols.grid.reference().home_each


def test_square_and_circle_are_series_of_target_steps(protocols):
    sq = protocols.square.points_m() * 1e3
    size = np.array(protocols.square.size) * 1e3
    np.testing.assert_allclose(sq.max(0) - sq.min(0), size, atol=GEOMETRY_ATOL_MM)
    steps = np.hypot(*np.diff(np.vstack([sq, sq[:1]]), axis=0).T)
    np.testing.assert_allclose(steps, protocols.square.spacing * 1e3, atol=1e-6)
    np.testing.assert_allclose(np.hypot(*size), protocols.square.diagonal * 1e3, atol=0.05)
    c = protocols.circle.points_m() * 1e3
    np.testing.assert_allclose(np.hypot(*(c - np.array(protocols.circle.center) * 1e3).T),
                               protocols.circle.diameter * 1e3 / 2, atol=GEOMETRY_ATOL_MM)
    for ref in (protocols.square.reference(), protocols.circle.reference()):
        assert not ref.home_each and ref.target(0).preview is not None


def test_phantom_walls(protocols):
    ph = protocols.phantom
    assert ph.names == ("A", "B")
    ref = ph.reference()
    assert ref.groups[0] == "A" and ref.groups[-1] == "B"
    assert not ref.starts_from_home(ref.groups.index("B"))     # retracted to the bifurcation
    inside = ph.centreline_m("A")[-1]
    np.testing.assert_allclose(ph.penetration_m(inside, "A"), 0.0)
    outside = inside + np.array([ph.half_width + 1.5e-3, 0.0])
    depth = ph.penetration_m(outside, "A", radius_m=0.0)
    assert 0.0 < depth[0] <= 1.5e-3 + 1e-12


def test_targets_file(tmp_path):
    good = tmp_path / "t.csv"
    good.write_text("x_mm,y_mm\n5,40\n10,60\n")
    ref = targets_from_csv(good)
    np.testing.assert_allclose(ref.points[:, :2], [[0.005, 0.04], [0.01, 0.06]])
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y\n5,40\n")
    with pytest.raises(ExperimentError, match="no column 'x_mm'"):
        targets_from_csv(bad)
    nan = tmp_path / "nan.csv"
    nan.write_text("x_mm,y_mm\n5,40\n,60\n")
    with pytest.raises(ExperimentError, match="line 3"):
        targets_from_csv(nan)


def test_protocol_file_rejects_unknown_keys(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text("grid: {nx: 4, spacing: 3 mm}\n")
    with pytest.raises(ExperimentError, match="spacing"):
        load_protocols(path)
    path.write_text("grid: {x: [22 mm, 2 mm]}\n")
    with pytest.raises(ExperimentError, match="min <= max"):
        load_protocols(path)


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    m2 = ControlModel.fit_dataset("M2")
    pts = np.array([[5.0, 50.0], [15.0, 70.0]]) * 1e-3
    log = tmp_path_factory.mktemp("run") / "cycles.csv"
    result = run(ModelRig(m2, seed=0), SwitchingController(m2), Reference.targets(pts), log=log)
    return result, pd.read_csv(log)


def test_metrics_have_exactly_the_issue_keys(small_run):
    result, cycles = small_run
    m = compute_metrics(result, cycles, experiment="target", rig="stand-in", diagonal_mm=63.2)
    assert set(m) == METRICS_KEYS
    assert set(m["vision"]) == FRAME_KEYS and set(m["truth"]) == FRAME_KEYS
    assert all(set(t) == TARGET_KEYS for t in m["targets"])
    assert [t["stop_reason"] for t in m["targets"]] == [o.reason for o in result.outcomes]
    json.dumps(m, allow_nan=False)
    errs = np.array([o.truth_error for o in result.outcomes]) * 1e3
    np.testing.assert_allclose(m["truth"]["mae_mm"], errs.mean())
    np.testing.assert_allclose(m["truth"]["sigma_mm"], errs.std(ddof=1))
    np.testing.assert_allclose(m["truth"]["norm_err_pct_diag"], 100 * errs.mean() / 63.2)
    arcs = np.array([o.truth_arc_length for o in result.outcomes]) * 1e3
    np.testing.assert_allclose(m["truth"]["mae_pct_arc"], np.mean(100 * errs / arcs))
    assert m["iterations"] == result.cycles == sum(t["cycles"] for t in m["targets"])
    assert m["n_converged"] == 2 and m["completion_s"] > 0


def test_figures_draw_what_they_say(small_run):
    result, cycles = small_run
    m = compute_metrics(result, cycles, experiment="target", rig="stand-in", diagonal_mm=63.2)
    fig = fig_positioning({"switching": cycles, "again": cycles}, target=1)
    axes = fig.get_axes()
    assert len(axes) == 3 and len(axes[2].get_lines()) == 2
    n = int((cycles["target"] == 1).sum())
    assert len(axes[2].get_lines()[0].get_xdata()) == n
    fig = fig_converged(m, cycles)
    target_line = fig.get_axes()[0].get_lines()[0]
    np.testing.assert_allclose(target_line.get_xdata(), [5.0, 15.0])
    fig = fig_modes({"switching": cycles})
    assert len(fig.get_axes()) == 3
    stats = chatter_stats(cycles)
    assert sum(stats["modes"].values()) == result.cycles


def test_trajectory_and_phantom_figures(protocols):
    m2 = ControlModel.fit_dataset("M2")
    ph = protocols.phantom
    ref = Reference(ph.points_m()[::4], home_each=False, groups=ph.groups()[::4])
    rows = []
    result = run(ModelRig(m2, seed=0), SwitchingController(m2), ref, on_cycle=rows.append)
    cycles = pd.DataFrame(rows)
    pen = phantom_penetrations(cycles, ph, ref.groups)
    assert set(pen) == {"A", "A back", "B", "total"} and all(p["count"] >= 0 for p in pen.values())
    m = compute_metrics(result, cycles, experiment="phantom", rig="stand-in", diagonal_mm=80.0)
    fig = fig_phantom(dict(m, _groups=ref.groups), cycles, ph, pen)
    labels = [line.get_label() for line in fig.get_axes()[0].get_lines()]
    assert any(label.startswith("A:") for label in labels)
    fig = fig_trajectory(m, cycles, ref.points[:, :2] * 1e3)
    ref_line = fig.get_axes()[0].get_lines()[1]
    np.testing.assert_allclose(ref_line.get_xdata(), ref.points[:, 0] * 1e3)


def test_outcomes_recovered_from_the_log_match_the_run(small_run):
    from mammobot_oc.experiments import outcomes_from_cycles
    result, cycles = small_run
    again = outcomes_from_cycles(cycles, result.controller)
    assert len(again.outcomes) == len(result.outcomes)
    for a, b in zip(again.outcomes, result.outcomes):
        assert (a.converged, a.cycles, a.reason) == (b.converged, b.cycles, b.reason)
        # the log keeps 6 significant digits
        np.testing.assert_allclose([a.error, a.truth_error, a.truth_arc_length],
                                   [b.error, b.truth_error, b.truth_arc_length], rtol=1e-5)


def test_figures_of_a_run_without_valid_errors_are_drawn(small_run):
    _, cycles = small_run
    blind = cycles.assign(error_mm=np.nan, truth_catheter_x_mm=cycles["target_x_mm"],
                          truth_catheter_y_mm=cycles["target_y_mm"])
    assert fig_modes({"blind": blind}).get_axes()[2].get_yscale() == "linear"
    assert fig_positioning({"blind": blind}).get_axes()[2].get_yscale() == "linear"
