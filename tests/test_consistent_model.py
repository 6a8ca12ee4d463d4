"""The consistent energy model MC (beyond the paper): physics properties, energy minimum, inverse,
AD derivatives, SX/MX, registration."""

import math

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from mammobot_oc.models import get_model, model_names
from mammobot_oc.models.consistent import ConsistentSettings, build_consistent
from mammobot_oc.params import load_robot_params

from fd import FD_RTOL, ad_jacobian, central_jacobian

ROBOT = load_robot_params(warn=False)
PARAMS = np.array([3e-4, 4e10])            # EI_c [N m^2], E_t [Pa]: NiTi-like, PHYSICS.md ranges
LENGTHS = np.array([0.02, 0.06, 0.1])
PULLS = np.array([0.0, 0.2e-3, 1e-3, 3e-3])


def _k_t(model, l, E_t):
    s = model.settings
    return 1.0 / ((s.tendon_path + l) / (E_t * math.pi * ROBOT.r_t ** 2) + s.drive_compliance)


def test_registered_and_labelled_as_not_from_the_paper():
    assert "MC" in model_names()
    model = get_model("MC")
    assert model.from_paper is False
    assert "not from it" in model.title
    assert model.free == ("EI_c", "E_t")
    assert model.free_units == ("N m^2", "Pa")


def test_straight_at_zero_pull_at_every_pressure():
    model = get_model("MC")
    kappa = model.curvature(LENGTHS[:, None], LENGTHS[:, None], np.array([0.0, 4e3, 34e3]),
                            params=PARAMS)
    np.testing.assert_array_equal(kappa, 0.0)  # exactly: max(0, -M_s) = 0


def test_tendon_only_pulls():
    model = get_model("MC")
    # a negative displacement (the drive pushes) leaves the tendon slack: straight
    kappa = model.curvature(0.06, 0.06 + np.array([0.1e-3, 1e-3]), 4e3, params=PARAMS)
    np.testing.assert_array_equal(kappa, 0.0)


def test_pressure_dead_band_and_stiffening():
    model = get_model("MC")
    l, P = 0.06, 34e3
    K_t = _k_t(model, l, PARAMS[1])
    M_s = math.pi * P * ROBOT.r_s ** 3
    edge = M_s / (ROBOT.r_c * K_t)                 # pull at which bending starts
    inside = model.curvature(l, l - 0.9 * edge, P, params=PARAMS)
    outside = model.curvature(l, l - 1.1 * edge, P, params=PARAMS)
    assert inside == 0.0 and outside > 0.0
    low = model.curvature(l, l - 2e-3, 4e3, params=PARAMS)
    high = model.curvature(l, l - 2e-3, 34e3, params=PARAMS)
    assert high < low                               # more pressure, less bending
    # PHYSICS.md: 4 -> 34 kPa reduces bending by about 10-25 % at a working pull
    assert 0.05 < 1.0 - high / low < 0.4


@pytest.mark.parametrize("sym", [ca.SX, ca.MX])
def test_forward_is_the_minimiser_of_the_energy(sym):
    model = get_model("MC", sym=sym)
    for l in LENGTHS:
        for d in PULLS:
            for P in (4e3, 34e3):
                kappa = float(model.curvature(l, l - d, P, params=PARAMS))
                energy = lambda k: float(model.energy(k, l, l - d, P, PARAMS)[0])  # noqa: E731
                best = minimize_scalar(energy, bounds=(-50.0, 200.0), method="bounded",
                                       options={"xatol": 1e-10})
                # bounded Brent to xatol 1e-10 1/m: the closed form must agree to 1e-6 1/m
                np.testing.assert_allclose(kappa, best.x, atol=1e-6)
                if kappa > 0:
                    # smooth there: the energy gradient vanishes at the closed-form root
                    dU = float(model.energy(kappa, l, l - d, P, PARAMS)[1])
                    scale = float(model.energy(1.0, l, l - d, P, PARAMS)[1])
                    np.testing.assert_allclose(dU, 0.0, atol=1e-9 * abs(scale))


def test_inverse_round_trip():
    model = get_model("MC")
    for l in LENGTHS:
        for P in (4e3, 34e3):
            kappa = np.array([1.0, 10.0, 40.0])
            l_t0 = model.tendon_length(kappa, l, P, params=PARAMS)
            back = model.curvature(l, l_t0, P, params=PARAMS)
            np.testing.assert_allclose(back, kappa, rtol=1e-12)  # exact algebra, rounding only
            # and kappa = 0 gives the edge of the dead band
            edge = model.tendon_length(0.0, l, P, params=PARAMS)
            assert model.curvature(l, edge, P, params=PARAMS) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("sym", [ca.SX, ca.MX])
def test_ad_derivatives_against_finite_differences(sym):
    model = get_model("MC", sym=sym)
    args = [0.06, 0.0575, 20e3, PARAMS]
    scale = np.array([0.06, 0.0575, 20e3, *PARAMS])
    np.testing.assert_allclose(ad_jacobian(model.forward, args, sym),
                               central_jacobian(model.forward, args, scale=scale),
                               rtol=FD_RTOL, atol=1e-12)
    inv_args = [20.0, 0.06, 20e3, PARAMS]
    scale = np.array([20.0, 0.06, 20e3, *PARAMS])
    np.testing.assert_allclose(ad_jacobian(model.inverse, inv_args, sym),
                               central_jacobian(model.inverse, inv_args, scale=scale),
                               rtol=FD_RTOL, atol=1e-15)


def test_sx_and_mx_agree():
    sx, mx = get_model("MC", sym=ca.SX), get_model("MC", sym=ca.MX)
    grid = np.meshgrid(LENGTHS, PULLS, [4e3, 34e3], indexing="ij")
    l, d, P = (g.ravel() for g in grid)
    np.testing.assert_allclose(sx.curvature(l, l - d, P, params=PARAMS),
                               mx.curvature(l, l - d, P, params=PARAMS), rtol=1e-14)


def test_settings_change_the_compliance():
    stiff = build_consistent(ROBOT, settings=ConsistentSettings(tendon_path=0.1))
    soft = build_consistent(ROBOT, settings=ConsistentSettings(tendon_path=1.0,
                                                               drive_compliance=1e-4))
    k_stiff = stiff.curvature(0.06, 0.058, 4e3, params=PARAMS)
    k_soft = soft.curvature(0.06, 0.058, 4e3, params=PARAMS)
    assert k_soft < k_stiff
    # rebuilt with other free parameters, the settings stay
    assert soft.with_params(free=("EI_c",)).settings == soft.settings


def test_settings_reject_unknown_keys():
    with pytest.raises(ValueError, match="unknown key 'path'"):
        ConsistentSettings.from_dict({"path": "0.3 m"})
