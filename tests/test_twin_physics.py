"""The digital twin's rod physics: the six checks of PHYSICS.md, hysteresis, pressure, slack.

Each tolerance is stated with its reason. Lengths in m, tensions in N, angles in rad.
"""

import math

import numpy as np
import pytest

from mammobot_oc.twin import Twin, load_twin_params
from mammobot_oc.twin.ccfit import cc_points
from mammobot_oc.twin.kinematics import base_rotation
from mammobot_oc.twin.reference import solve_reference
from mammobot_oc.twin.rod import sheath_moment_inverse

#: RK4 with 16 steps per segment on an arc with kappa h <= 0.03 rad: global position error of order
#: L (kappa h)^4 / 100 ~ 1e-9 m; 1e-8 m leaves a margin of ten and is still far below a micron.
RK4_ARC_TOL_M = 1e-8


@pytest.fixture(scope="module")
def base():
    return load_twin_params()


def ideal(params, *, gravity=(0.0, 0.0, 0.0)):
    """No misalignment, given gravity, no friction, no sheath stiffness: the clean rod."""
    return params.with_values({"mount.base_tilt": 0.0, "mount.base_roll": 0.0,
                               "mount.gravity_x": gravity[0], "mount.gravity_y": gravity[1],
                               "mount.gravity_z": gravity[2], "tendon.mu": 0.0,
                               "sheath.EI_membrane": 0.0})


def uniform(params):
    """The notched section made like the proximal tube: uniform stiffness and lever arm."""
    c = params.catheter
    return (params.with_value("catheter.EI_notched", c.EI_proximal)
            .with_value("catheter.lever_notched", c.lever_proximal))


def sweep(twin, length, displacements, pressure):
    return [twin.pose(length, d, pressure) for d in displacements]


# ----------------------------------------------------------------------------- check 1
def test_check1_frictionless_uniform_bare_rod_is_exact_cc(base):
    params = uniform(ideal(base))
    twin = Twin(params)
    twin.reset()
    for length, disp in ((0.03, 1e-3), (0.07, 3e-3), (0.1, 5e-3)):
        st = twin.pose(length, disp, 0.0)
        kappa = st.tendon_tension * params.catheter.lever_proximal / params.catheter.EI_proximal
        pts = st.catheter_centreline
        cx, cy = cc_points(st.catheter_arclength, kappa)
        # kappa = T d / EI exactly; the remaining error is RK4's on the arc
        np.testing.assert_allclose(pts[:, 0], cx, atol=RK4_ARC_TOL_M)
        np.testing.assert_allclose(pts[:, 1], cy, atol=RK4_ARC_TOL_M)
        np.testing.assert_allclose(pts[:, 2], 0.0, atol=1e-15)          # planar, no weight
        # the tip angle is the integral of a constant curvature: exact to rounding
        np.testing.assert_allclose(st.tip_angle, kappa * length, rtol=1e-12)
        np.testing.assert_allclose(st.curvature_fit, kappa, rtol=1e-6)   # CC fit of an arc


# ----------------------------------------------------------------------------- check 2
def test_check2_cantilever_under_own_weight_matches_euler_bernoulli(base):
    # gravity toward +x (the tendon side), so the tendon goes slack and only the weight bends it
    params = uniform(ideal(base, gravity=(1.0, 0.0, 0.0)))
    params = params.with_value("sheath.weight_per_length", 0.0)
    twin = Twin(params)
    twin.reset()
    length = 0.1
    st = twin.pose(length, 0.0, 0.0)
    w, EI = params.catheter.weight_per_length, params.catheter.EI_proximal
    expected = w * length ** 4 / (8.0 * EI)
    assert st.slack
    # small-deflection theory neglects terms of relative order (w L^3 / EI)^2 = 9e-5 here (the
    # shortening of the lever arms); RK4's error is far smaller: 1e-3 relative is a safe bound
    np.testing.assert_allclose(st.catheter_tip[0], expected, rtol=1e-3)
    # and the tip slope w L^3 / (6 EI), same reasoning
    np.testing.assert_allclose(st.tip_angle, w * length ** 3 / (6.0 * EI), rtol=1e-3)


def test_out_of_plane_droop_matches_euler_bernoulli(base):
    # gravity along -z with a straight rod: the linear out-of-plane beam; trapezoid sums on 49
    # nodes are exact for the cubic moment to about (h/L)^2 = 4e-4 relative
    params = uniform(ideal(base, gravity=(0.0, 0.0, -1.0))).with_value("sheath.weight_per_length",
                                                                      0.0)
    twin = Twin(params)
    twin.reset()
    st = twin.pose(0.1, 0.0, 0.0)
    w, EI = params.catheter.weight_per_length, params.catheter.EI_proximal
    np.testing.assert_allclose(st.catheter_tip[2], -w * 0.1 ** 4 / (8 * EI), rtol=2e-3)


# ----------------------------------------------------------------------------- check 3
def hysteresis_deg(params, length=0.06, pressure=20e3):
    twin = Twin(params)
    twin.reset()
    up = np.linspace(0.0, 5e-3, 21)
    a_up = np.array([twin.pose(length, d, pressure).tip_angle for d in up])
    a_down = np.array([twin.pose(length, d, pressure).tip_angle for d in up[::-1]])[::-1]
    return np.degrees(np.max(np.abs(a_up - a_down)))


def test_check3_no_hysteresis_without_friction(base):
    params = base.with_value("tendon.mu", 0.0)
    # with mu = 0 the tension is uniform and the solve is path-independent: only the Newton
    # tolerance (1e-8 N on 16 N) separates the branches, far below 1e-6 deg
    np.testing.assert_allclose(hysteresis_deg(params), 0.0, atol=1e-6)


def test_hysteresis_present_with_friction(base):
    # PHYSICS.md: 3-6 degrees of tip-angle hysteresis between loading and unloading
    loop = hysteresis_deg(base)
    assert 3.0 <= loop <= 8.0, loop
    assert hysteresis_deg(base.with_value("tendon.mu", 0.1)) > loop    # more friction, wider loop


def test_check3_backlash_dead_band_only_with_backlash(base):
    from mammobot_oc.twin import ActuatorPositions
    per_rad = base.drive.tendon_per_rad
    commands = np.r_[np.linspace(0, 2e-3, 9), np.linspace(2e-3, 0, 9)[1:]]
    for b in (0.0, 0.2e-3):
        twin = Twin(base.with_value("tendon.backlash", b))
        twin.reset()
        realised = np.array([twin.step(ActuatorPositions(0.0, c / per_rad, 0.0), 0.0, 0.1)
                             .tendon_displacement for c in commands])
        expected = np.empty_like(commands)
        y = 0.0
        for i, c in enumerate(commands):          # the play operator, by hand
            y = min(max(y, c - b), c + b)
            expected[i] = y
        np.testing.assert_allclose(realised, expected, atol=1e-15)   # exact arithmetic
        if b == 0.0:
            np.testing.assert_allclose(realised, commands, atol=1e-15)
        else:
            # just after the reversal the output stands still: a dead band of 2 b
            assert realised[9] == realised[8] == commands[8] - b


# ----------------------------------------------------------------------------- check 4
def test_check4_no_pressure_effect_without_sheath_stiffness_or_pressure(base):
    twin = Twin(base.with_value("sheath.EI_membrane", 0.0))
    twin.reset()
    tips = [twin.pose(0.06, 3e-3, P).catheter_tip for P in (0.0, 4e3, 34e3)]
    # M_sheath = M_c tanh(0) = 0 identically: the pressure drops out to rounding
    np.testing.assert_allclose(tips[1], tips[0], atol=1e-12)
    np.testing.assert_allclose(tips[2], tips[0], atol=1e-12)
    twin_p = Twin(base)
    twin_p.reset()
    # P -> 0 with a stiff membrane: the collapse moment pi P r_s^3 -> 0 takes the effect away
    # continuously: at 1 mPa it is 5e-11 N m against 1e-2 N m of tendon moment
    np.testing.assert_allclose(twin_p.pose(0.06, 3e-3, 1e-3).catheter_tip, tips[0], atol=1e-9)


def test_pressure_stiffens_and_robot_is_straight_at_zero_pull(base):
    params = ideal(base).with_value("sheath.EI_membrane", base.sheath.EI_membrane)
    twin = Twin(params)
    kappa = {}
    for P in (4e3, 34e3):
        twin.reset()
        sweep(twin, 0.06, np.linspace(0, 3e-3, 7), P)
        kappa[P] = twin.state.curvature_fit
        twin.reset()
        st = twin.pose(0.06, 0.0, P)
        np.testing.assert_allclose(st.catheter_tip[0], 0.0, atol=1e-15)   # odd sheath law
    reduction = 1.0 - kappa[34e3] / kappa[4e3]
    assert 0.10 <= reduction <= 0.25, reduction                        # PHYSICS: 10-25 %


def test_sheath_inversion_solves_the_constitutive_law():
    rng = np.random.default_rng(3)
    for _ in range(200):
        EI = 10 ** rng.uniform(-4.5, -2.3)
        M_c = 10 ** rng.uniform(-6, -2.5)
        EI_m = 10 ** rng.uniform(-5, -3)
        M = rng.uniform(-2e-2, 2e-2)
        u = float(sheath_moment_inverse(M, EI, M_c, EI_m))
        # five monotone Newton steps reach rounding level: residual below 1e-12 of the moment
        np.testing.assert_allclose(EI * u + M_c * math.tanh(EI_m * u / M_c), M,
                                   atol=1e-12 * max(abs(M), 1e-6))


# ----------------------------------------------------------------------------- check 5
def tip_for_steps(base, n, mu):
    params = (ideal(base, gravity=(-1.0, 0.0, 0.0)).with_value("numerics.steps_per_segment", n)
              .with_value("tendon.mu", mu).with_value("sheath.EI_membrane", 3e-4))
    twin = Twin(params)
    twin.reset()
    for d in np.linspace(0.0, 3e-3, 4):
        st = twin.pose(0.07, d, 20e3, sheath_length=0.075)
    return st.catheter_tip


def test_check5_grid_convergence(base):
    ns = (8, 16, 32, 64)
    for mu, min_ratio in ((0.0, 8.0), (0.05, 1.8)):
        tips = [tip_for_steps(base, n, mu) for n in ns]
        diffs = [np.linalg.norm(tips[i + 1] - tips[i]) for i in range(3)]
        # RK4 is 4th order (ratio 16 per halving) where the tension is uniform; the capstan's
        # explicit step is 1st order (ratio 2). Ratios above 8 and 1.8 leave room for round-off.
        assert diffs[0] / diffs[1] > min_ratio and diffs[1] / diffs[2] > min_ratio, (mu, diffs)
        assert diffs[-1] < (1e-9 if mu == 0.0 else 1e-7)                # converged to sub-um


# ----------------------------------------------------------------------------- check 6
@pytest.mark.parametrize("mu", [0.0, 0.05])
def test_check6_casadi_shooting_agrees_with_scipy_solve_ivp(base, mu):
    params = base.with_values({"mount.gravity_x": -1.0, "mount.gravity_z": 0.0, "tendon.mu": mu})
    twin = Twin(params)
    twin.reset()
    m = params.mount
    R = base_rotation(m.base_tilt, m.base_tilt_azimuth, m.base_roll)
    g_local = R.T @ m.gravity
    for L, disp, P, l_s in ((0.03, 2e-3, 4e3, 0.03), (0.07, 3e-3, 20e3, 0.075),
                            (0.1, 5e-3, 34e3, 0.095)):
        twin.reset()
        p = twin.rod_vector(L, min(l_s, L), max(l_s - L, 0.0), disp, P, g_local)
        ours = twin.solve_rod(p, L)
        ref = solve_reference(p, z0=(0.0, 10.0))
        assert ref.success
        # frictionless: both integrate the same ODE, RK4(16 steps) vs DOP853(1e-10): the
        # difference is RK4's error, about 1e-9 m (check 5). With friction the explicit capstan
        # step is first order: 3e-8 m at 16 steps (check 5), so 1e-6 m and 2e-4 on the tension
        tol = 1e-8 if mu == 0.0 else 1e-6
        np.testing.assert_allclose([ours.x[-1], ours.y[-1]], ref.tip, atol=tol)
        np.testing.assert_allclose(ours.tension, ref.tension, rtol=1e-7 if mu == 0 else 2e-4)
        np.testing.assert_allclose(ours.T[-1], ref.tension_tip, rtol=1e-7 if mu == 0 else 2e-4)


# ----------------------------------------------------------------------------- tendon
def test_tendon_cannot_push_and_stretch_absorbs_travel(base):
    twin = Twin(ideal(base))
    twin.reset()
    st = twin.pose(0.06, -1e-3, 20e3)            # the drive pays out: the tendon goes slack
    assert st.slack and st.tendon_tension == 0.0
    np.testing.assert_allclose(st.catheter_tip[0], 0.0, atol=1e-15)
    st = twin.pose(0.06, 5e-3, 20e3)
    c, t = base.catheter, base.tendon
    geometric = c.lever_notched * st.tip_angle   # at L = 40 mm... here a lower bound
    stretch = st.tendon_tension * (t.path_length / t.EA + t.drive_compliance)
    # PHYSICS: stretch absorbs about 75 % of the travel; the geometry takes the rest
    assert 0.55 < stretch / 5e-3 < 0.85, stretch
    assert geometric < 5e-3


def test_superelastic_plateau_softens_the_tendon(base):
    twin = Twin(ideal(base))
    twin.reset()
    disp = np.array([4e-3, 5e-3, 12e-3, 13e-3])
    tensions = np.array([twin.pose(0.06, d, 4e3).tendon_tension for d in disp])
    slopes = np.diff(tensions)[[0, 2]]
    # above about 24 N the tendon yields on its plateau: per mm of pull the tension rises by a
    # fraction of its elastic rate (plateau EA / EA = 5 %, diluted by the bending compliance)
    assert tensions[0] < base.tendon.plateau_force < tensions[-1]
    assert slopes[1] < 0.3 * slopes[0], slopes


def test_check6_shooting_agrees_with_the_energy_minimum(base):
    # a variational formulation (finite elements, trust-region minimum of the potential energy)
    # against the shooting of the balance equations: frictionless, linear tendon, weight in-plane
    from mammobot_oc.twin.energy import solve_energy
    params = base.with_values({"mount.gravity_x": -1.0, "mount.gravity_z": 0.0, "tendon.mu": 0.0,
                               "tendon.plateau_force": 1000.0})
    twin = Twin(params)
    twin.reset()
    m = params.mount
    g_local = base_rotation(m.base_tilt, m.base_tilt_azimuth, m.base_roll).T @ m.gravity
    for L, disp, P, l_s in ((0.03, 2e-3, 4e3, 0.03), (0.1, 5e-3, 34e3, 0.1)):
        p = twin.rod_vector(L, l_s, 0.0, disp, P, g_local)
        ours = twin.solve_rod(p, L)
        coarse, fine = solve_energy(p, 40), solve_energy(p, 80)
        shoot = np.array([ours.x[-1], ours.y[-1]])
        e_coarse, e_fine = coarse.tip - shoot, fine.tip - shoot
        # the elements are second order: halving h quarters the difference (3.5-4.5 allows for
        # the shooting's own 1e-9 m error and the optimiser's tolerance) ...
        ratio = np.linalg.norm(e_coarse) / np.linalg.norm(e_fine)
        assert 3.5 < ratio < 4.5, ratio
        # ... so Richardson's extrapolation removes it: what is left is 1e-9-level
        extrapolated = fine.tip + (fine.tip - coarse.tip) / 3.0
        np.testing.assert_allclose(extrapolated, shoot, atol=2e-8)
        np.testing.assert_allclose(fine.tension + (fine.tension - coarse.tension) / 3.0,
                                   ours.tension, rtol=1e-7)
