"""The MPC following a path: the reference's slow arrival at each waypoint, the tendon play
(compensated and estimated at reversals) and the alignments a path's waypoints get."""

from __future__ import annotations

import math
import types
import warnings

import numpy as np
import pytest

from control_problems import LIMITS, ModelRig
from mammobot_oc.control import ControlModel, MpcController, MpcSettings, Reference, StopRules, run
from mammobot_oc.control.base import Target
from mammobot_oc.control.model import cc_config
from mammobot_oc.control.mpc_model import PredictionModel
from mammobot_oc.control.mpc_problem import MpcBounds, MpcError, _arrival_fractions, ramp_reference
from mammobot_oc.models import get_model
from mammobot_oc.twin.kinematics import play
from mammobot_oc.vision.observation import Observation

M2_PARAMS = (1.49e-3, 1.03e10)
RIG = MpcBounds(insert_per_cycle_m=0.87e-3, tendon_per_cycle_m=0.5e-3,
                catheter_length_range_m=(0.0, 0.1), tendon_range_m=(-0.26e-3, 9.4e-3),
                insert_travel_range_m=(-1.7e-3, 0.101), align_threshold_m=6e-3)
#: fractions are exact arithmetic on floats
EXACT = 1e-12
#: the play estimate from noiseless tips of a plant the model gets right: the linearised
#: curvature response over one cycle's move, to within a tenth of the true half-width
PLAY_TOL = 0.1


@pytest.fixture(scope="module")
def m2_prediction():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return PredictionModel(get_model("M2"))


@pytest.fixture(scope="module")
def m2() -> ControlModel:
    return ControlModel.fit_dataset("M2")


# ----------------------------------------------------------------------- slow arrival
@pytest.mark.parametrize("cycles", [0.1, 0.35, 0.5, 1.0, 1.3, 2.0, 4.7, 10.0])
@pytest.mark.parametrize("arrive", [0.2, 0.3, 1.0])
def test_arrival_fractions_reach_the_end_within_the_limit_and_slowly(cycles, arrive):
    f = _arrival_fractions(cycles, arrive)
    assert f[0] == 0.0 and f[-1] == 1.0
    steps = np.diff(f) * cycles            # in per-cycle limits
    assert np.all(steps > 0) and np.all(steps <= 1.0 + EXACT)
    if arrive < 1.0:
        assert steps[-1] <= 1.5 * arrive + EXACT
        if cycles > 1.5 * arrive:
            np.testing.assert_allclose(steps[-1], arrive, atol=EXACT)
        # at most one cycle more than at the limit to the end
        assert len(steps) <= math.ceil(cycles - 1e-9) + 1
    else:
        assert len(steps) == max(1, math.ceil(cycles - 1e-9))


def test_ramp_reference_arrives_slowly_at_a_waypoint_and_passes_through_it(m2_prediction):
    x0 = np.array([0.03, 0.5e-3, 0.0])
    points = np.array([[0.004, 0.034], [0.006, 0.037]])
    kw = dict(horizon=30, pressure_pa=4e3, model_params=M2_PARAMS, bounds=RIG,
              return_states=True)
    ref, states = ramp_reference(m2_prediction, x0, points, arrive_fraction=0.3, **kw)
    ref1, states1 = ramp_reference(m2_prediction, x0, points, arrive_fraction=1.0, **kw)
    hit = int(np.argmin(np.linalg.norm(ref - points[0], axis=1)))
    np.testing.assert_allclose(ref[hit], points[0], atol=1e-12)
    limit = np.array([RIG.insert_per_cycle_m, RIG.tendon_per_cycle_m])
    into = np.abs(states[hit, :2] - states[hit - 1, :2]) / limit
    assert into.max() <= 0.3 + EXACT           # the last cycle into the waypoint: slow
    assert np.all(np.abs(np.diff(states[:, :2], axis=0)) / limit <= 1 + EXACT)
    # the last point is reached as before (no slow arrival at the end of the preview)
    np.testing.assert_allclose(ref[-1], points[-1], atol=1e-12)
    np.testing.assert_allclose(ref1[-1], points[-1], atol=1e-12)
    with pytest.raises(MpcError, match="arrive_fraction"):
        ramp_reference(m2_prediction, x0, points, arrive_fraction=0.0, **kw)


def test_a_target_out_of_the_tendons_reach_is_not_shifted_onto(m2_prediction):
    # a tip the model reaches, and one further out and lower: the first is met exactly
    # (the segment is shifted onto it), the second ends at the model's tip of the clipped
    # configuration (the target's arc length, the tendon at its end) and is reported
    x0 = np.array([0.03, 0.5e-3, 0.0])
    kw = dict(horizon=120, pressure_pa=4e3, model_params=M2_PARAMS, bounds=RIG)
    near = np.array([0.010, 0.045])
    report: dict = {}
    ref = ramp_reference(m2_prediction, x0, near, report=report, **kw)
    np.testing.assert_allclose(ref[-1], near, atol=1e-12)
    assert report == {"unreachable": []}
    l_far = cc_config(0.040, 0.020)[0]
    at_end = np.asarray(m2_prediction.tip_disturbed(np.array([l_far, RIG.tendon_range_m[1], 0.0]),
                                                    4e3, np.array(M2_PARAMS), 0.0)).ravel()
    far = np.array([0.040, 0.020])
    assert np.linalg.norm(at_end - far) > 2e-3        # out of reach indeed (3.9 mm)
    ref = ramp_reference(m2_prediction, x0, far, report=report, **kw)
    assert report == {"unreachable": [0]}
    np.testing.assert_allclose(ref[-1], at_end, atol=1e-12)
    # a path: only the out-of-reach point is reported, the reachable one is still met
    ref = ramp_reference(m2_prediction, x0, np.array([near, far]), report=report, **kw)
    assert report == {"unreachable": [1]}
    hit = int(np.argmin(np.linalg.norm(ref - near, axis=1)))
    np.testing.assert_allclose(ref[hit], near, atol=1e-12)


# ----------------------------------------------------------------------- tendon play
class PlayRig(ModelRig):
    """:class:`ModelRig` whose tendon drive has a play of half-width ``play_m``: the plant bends
    with the drive's output, the report gives the servo's travel."""

    def __init__(self, plant, *, play_m: float, **kw):
        super().__init__(plant, **kw)
        self.play_m = play_m
        self.out = 0.0

    def home(self):
        self.out = 0.0
        return super().home()

    def apply(self, command):
        report = super().apply(command)
        self.out = play(self.out, self.d, self.play_m)
        return report

    def _tip(self, l):
        return self.plant.tip(l, self.out) if l > 0 else np.zeros(3)


def _controller(m2, **kw) -> MpcController:
    ctrl = MpcController(m2, MpcSettings(horizon=10, **kw))
    rig = ModelRig(m2)
    ctrl.reset(rig.read(), LIMITS)
    return ctrl


@pytest.mark.parametrize("move", [0.3e-3, -0.05e-3, -0.3e-3])
def test_a_planned_output_move_is_commanded_through_the_play(m2, move):
    """The servo move :meth:`_through_play` commands moves the play's output by the plan."""
    w = 0.12e-3
    ctrl = _controller(m2, tendon_play=w, tendon_play_gain=0.0)
    u = 2e-3
    b = u - w                          # engaged on the pull side (the last move pulled)
    ctrl._tendon_out, ctrl._tendon_side = b, 1
    du = ctrl._through_play(move, u, np.array([0.05, b, 0.0]), math.nan, 4e3)
    np.testing.assert_allclose(play(b, u + du, w), b + move, atol=EXACT)
    assert abs(du) == pytest.approx(abs(move) + (2 * w if move < 0 else 0.0), abs=EXACT)


@pytest.mark.parametrize("start_mm", [0.0, 0.25])
def test_the_play_estimate_recovers_a_known_play(m2, start_mm):
    """A zig-zag across the robot reverses the tendon at every point: from a first value of 0 or
    0.25 mm the estimate comes to the plant's 0.15 mm, and the points are reached."""
    true = 0.15e-3
    ctrl = MpcController(m2, MpcSettings(horizon=10, tendon_play=start_mm * 1e-3))
    rig = PlayRig(m2, play_m=true, noise_m=0.0, creep=0.95)
    points = np.array([[6, 45], [9, 47], [6, 49], [9, 51], [6, 53], [9, 55], [6, 57]]) * 1e-3
    result = run(rig, ctrl, Reference.trajectory(points), rules=StopRules(max_cycles=80))
    assert all(o.converged for o in result.outcomes)
    np.testing.assert_allclose(ctrl.play_, true, rtol=PLAY_TOL)


# ----------------------------------------------------------------------- alignments on a path
def _observation(tip, lead):
    """Catheter tip ``tip`` (m) with the sheath tip ``lead`` behind it along y."""
    tip = np.array([tip[0], tip[1], 0.0])
    return Observation(0.0, tip, tip - np.array([0.0, lead, 0.0]), True, True, 1.0)


def test_a_path_aligns_toward_its_waypoint_early_and_stops_short_of_it(m2):
    ctrl = _controller(m2)
    s = ctrl.settings
    tip, lead = np.array([2e-3, 60e-3]), -3.5e-3      # catheter 3.5 mm behind the sheath
    l = 60e-3
    ahead = np.array([2e-3, 62e-3, 0.0])
    obs = _observation(tip, lead)
    waypoint = Target(ahead, preview=np.array([[2e-3, 68e-3, 0.0]]))
    move = ctrl._alignment(obs, waypoint, l, lead, abs(lead), 2e-3)
    # toward the waypoint, stopping short of its arc length
    to_go = cc_config(*ahead[:2])[0] - l
    assert move is not None and 0 < move <= min(abs(lead), ctrl.limits.align_per_cycle_m)
    np.testing.assert_allclose(move, to_go - s.align_waypoint_short, atol=EXACT)
    # a target to converge on is not aligned for before the threshold
    assert ctrl._alignment(obs, Target(ahead), l, lead, abs(lead), 2e-3) is None


def test_a_near_waypoint_is_reached_before_the_alignment(m2):
    ctrl = _controller(m2)
    s = ctrl.settings
    near = np.array([2e-3, 60.2e-3, 0.0])
    waypoint = Target(near, preview=np.array([[2e-3, 65e-3, 0.0]]))
    lead = -6.1e-3                                    # past the threshold
    obs = _observation([2e-3, 60e-3], lead)
    assert ctrl._alignment(obs, waypoint, 60e-3, lead, abs(lead), 0.2e-3) is None
    # ... but not beyond the allowance
    lead = -(s.align_threshold + s.align_waypoint_allowance)
    obs = _observation([2e-3, 60e-3], lead)
    move = ctrl._alignment(obs, waypoint, 60e-3, lead, abs(lead), 0.2e-3)
    np.testing.assert_allclose(move, ctrl.limits.align_per_cycle_m)
    # the problem's lead bound on a path is the threshold plus the allowance
    assert s.align_waypoint_allowance > 0
