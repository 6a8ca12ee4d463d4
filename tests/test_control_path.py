"""Trajectories followed as paths (the runner's path mode) against a series of target steps, on
the kinematic stand-in of the rig (tests/control_problems.py)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from control_problems import ModelRig
from mammobot_oc.control import (ControlModel, MpcController, MpcSettings, Reference, StopRules,
                                 SwitchingController, SwitchingSettings, run)

TOLERANCE_M = StopRules().tolerance
#: two paths (groups): a short bend, then from home again a straight-on pair
POINTS = np.array([[10.0, 45.0], [11.0, 48.0], [12.0, 51.0], [6.0, 40.0], [6.5, 43.0]]) * 1e-3
GROUPS = ("A", "A", "A", "B", "B")


@pytest.fixture(scope="module")
def m2() -> ControlModel:
    return ControlModel.fit_dataset("M2")


class Recording(SwitchingController):
    """The latched switching law that records resets and targets (a path follower if asked)."""

    def __init__(self, model, follows_paths: bool):
        super().__init__(model, SwitchingSettings(variant="latched"), name="recording")
        self.follows_paths = follows_paths
        self.resets = 0
        self.targets = []

    def reset(self, report, limits):
        self.resets += 1
        super().reset(report, limits)

    def step(self, observation, target, report):
        self.targets.append(target)
        return super().step(observation, target, report)


def _reference():
    return Reference(POINTS, home_each=False, preview=10, groups=GROUPS)


def test_preview_stays_within_its_path():
    ref = _reference()
    assert ref.target(0).preview.shape == (2, 3)
    assert ref.target(2).preview is None                 # the next point starts from home
    np.testing.assert_array_equal(ref.target(3).preview, ref.points[4:5])
    assert [ref.ends_path(i) for i in range(5)] == [False, False, True, False, True]


def test_a_path_follower_is_reset_once_per_path_and_passes_points_without_dwell(m2, tmp_path):
    ctrl = Recording(m2, follows_paths=True)
    rig = ModelRig(m2, seed=3)
    homes = []
    rig_home = rig.home
    rig.home = lambda: (homes.append(1), rig_home())[1]
    log = tmp_path / "cycles.csv"
    result = run(rig, ctrl, _reference(), log=log)
    assert ctrl.resets == 2 and len(homes) == 2
    assert result.n_converged == 5
    frame = pd.read_csv(log)
    dwell = StopRules().dwell
    for index, group in frame.groupby("target"):
        steps = group[group["mode"] != "end"]
        end = group[group["mode"] == "end"].iloc[0]
        assert end["error_mm"] < TOLERANCE_M * 1e3
        within = steps["error_mm"].to_numpy()[::-1] < TOLERANCE_M * 1e3
        run_in = int(np.argmin(within)) if not within.all() else len(within)
        if index in (0, 2, 3, 4):    # a path's first and last points: the dwell
            assert run_in == dwell - 1
        else:                        # passed at or beyond the point, else after the dwell
            tangent = POINTS[index] - POINTS[index - 1]
            tip = end[["obs_catheter_x_mm", "obs_catheter_y_mm"]].to_numpy(float) * 1e-3
            beyond = np.dot(tip - POINTS[index], tangent) >= 0
            assert run_in <= dwell - 1 and (beyond or run_in == dwell - 1)
    # a point's outcome is the error at passing it (the metrics of Tables III-IV)
    ends = frame[frame["mode"] == "end"]
    np.testing.assert_allclose([o.truth_error * 1e3 for o in result.outcomes],
                               ends["truth_error_mm"].to_numpy(), rtol=1e-5)
    # the previews a path follower saw never crossed into the next path
    for t in ctrl.targets:
        if t.preview is not None:
            assert all(GROUPS[i] == GROUPS[t.index] for i in range(t.index, t.index + 1
                                                                   + len(t.preview)))


def test_a_controller_without_paths_runs_target_steps(m2):
    ctrl = Recording(m2, follows_paths=False)
    result = run(ModelRig(m2, seed=3), ctrl, _reference())
    assert ctrl.resets == 5 and result.n_converged == 5
    off = Recording(m2, follows_paths=True)
    run(ModelRig(m2, seed=3), off, Reference(POINTS, home_each=False, preview=10, groups=GROUPS,
                                              path=False))
    assert off.resets == 5


def test_mpc_follows_a_path_through_its_points(m2, tmp_path):
    ctrl = MpcController(m2, MpcSettings(horizon=10))
    pts = np.array([[10.0, 45.0], [12.0, 49.0], [14.0, 53.0], [16.0, 56.0]]) * 1e-3
    log = tmp_path / "cycles.csv"
    result = run(ModelRig(m2, seed=1), ctrl, Reference.trajectory(pts), log=log)
    assert result.n_converged == 4
    frame = pd.read_csv(log)
    assert (frame[frame["mode"] != "end"]["target"].diff().fillna(0) >= 0).all()
    # after the first point the path goes on without a stop: fewer cycles per point than the
    # first point's approach from the retracted start
    assert max(o.cycles for o in result.outcomes[1:]) < result.outcomes[0].cycles


def test_a_point_that_must_converge_is_not_passed_on_the_way(m2, tmp_path):
    """Where the reference gives pass tolerances, 0 means converge (a phantom branch's end)."""
    ctrl = Recording(m2, follows_paths=True)
    ref = Reference(POINTS[:3], home_each=False, preview=10, pass_tolerance=(0.0, 0.0, 0.0))
    log = tmp_path / "cycles.csv"
    run(ModelRig(m2, seed=3), ctrl, ref, log=log)
    ends = pd.read_csv(log).query("mode == 'end'")
    assert (ends["stop_reason"] == "converged").all()
