"""The MPC's state and disturbance estimation on the kinematic stand-in (tests/control_problems.py):
the growth efficiency is learnt from the observed growth, and a stiffness 30 % off still
converges with both disturbance models."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from control_problems import ModelRig, wrong_plant
from mammobot_oc.control import ControlModel, MpcController, MpcSettings, Reference, StopRules, run

#: the growth-efficiency estimate's spread from 0.05 mm observation noise on 0.87 mm steps,
#: filtered at gain 0.3 (about 0.03), with margin
EFFICIENCY_TOL = 0.08
TARGET = np.array([[12.0, 50.0]]) * 1e-3


@pytest.fixture(scope="module")
def m2() -> ControlModel:
    return ControlModel.fit_dataset("M2")


def test_growth_efficiency_is_learnt_from_the_observed_growth(m2, tmp_path):
    creep = 0.7
    ctrl = MpcController(m2, MpcSettings(horizon=10))
    log = tmp_path / "cycles.csv"
    result = run(ModelRig(m2, seed=2, creep=creep), ctrl, Reference.targets(TARGET), log=log)
    assert result.n_converged == 1
    frame = pd.read_csv(log)
    grown = frame[frame["cmd_mode"] == "grow"]
    assert len(grown) > 20
    np.testing.assert_allclose(ctrl.efficiency_["grow"], creep, atol=EFFICIENCY_TOL)
    # the length the prediction starts from is the observed one, not the servo travel's
    steps = frame[frame["mode"] == "mpc"]
    np.testing.assert_allclose(steps["info_l_m"].iloc[-1], steps["info_l_exec_m"].iloc[-1],
                               atol=0.3e-3)


@pytest.mark.parametrize("disturbance_model", ["curvature", "output"])
def test_a_stiffness_30_percent_off_still_converges(m2, disturbance_model):
    ctrl = MpcController(m2, MpcSettings(horizon=10, disturbance_model=disturbance_model))
    result = run(ModelRig(wrong_plant(m2, 1.3), seed=4), ctrl, Reference.targets(TARGET),
                 rules=StopRules(max_cycles=150))
    assert result.n_converged == 1
    assert result.outcomes[0].truth_error < StopRules().tolerance


def test_curvature_disturbance_waits_for_a_catheter_long_enough(m2, tmp_path):
    """Tip noise maps to curvature as 2 sigma / l^2: no curvature estimate from a short catheter."""
    ctrl = MpcController(m2, MpcSettings(horizon=10))
    log = tmp_path / "cycles.csv"
    run(ModelRig(wrong_plant(m2, 1.3), seed=5, noise_m=0.2e-3), ctrl, Reference.targets(TARGET),
        log=log, rules=StopRules(max_cycles=30))
    steps = pd.read_csv(log).query("mode == 'mpc'")
    short = steps["info_l_m"] < ctrl.settings.curvature_min_length
    assert short.any() and (~short).any()
    assert (steps.loc[short, "info_disturbance_kappa_per_m"] == 0.0).all()
    assert (steps.loc[~short, "info_disturbance_kappa_per_m"] != 0.0).all()
