"""An independent solve of the twin's planar rod with scipy (``solve_ivp`` + ``root``).

All values in SI units. The same equations as :mod:`mammobot_oc.twin.rod` ((R1)-(R3)), integrated by
an adaptive Runge-Kutta method (DOP853) per segment with the tendon tension as an ODE state: on the
loading branch from a relaxed tendon the capstan law is ``T' = -mu T |u|`` (pure slip), with
``mu = 0`` the tension is uniform. The shooting residual is solved by ``scipy.optimize.root``. It is
the cross-check of the CasADi formulation (fixed-step RK4, friction with memory) and the baseline of
``benchmarks/bench_twin.py``. It has no friction memory, so it covers loading from rest only.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import root

from .rod import ROD_INPUTS

__all__ = ["solve_reference", "ReferenceSolution"]


def _invert(moment, EI, M_c, EI_m):
    """u with EI u + M_c tanh(EI_m u / M_c) = moment, Newton to machine precision (float)."""
    if M_c <= 0.0 or EI_m == 0.0:
        return moment / EI
    u = moment / (EI + EI_m)
    for _ in range(60):
        th = math.tanh(EI_m * u / M_c)
        step = (EI * u + M_c * th - moment) / (EI + EI_m * (1.0 - th * th))
        u -= step
        if abs(step) <= 1e-15 * max(abs(u), 1e-12):
            break
    return u


class ReferenceSolution:
    """Result of :func:`solve_reference`: base moment, base tension, tip, and the dense shape."""

    def __init__(self, z, tip, theta_tip, tension_tip, success, s, xy):
        self.base_moment, self.tension = float(z[0]), float(z[1])
        self.tip = tip
        self.theta_tip = theta_tip
        self.tension_tip = tension_tip
        self.success = success
        self.s, self.xy = s, xy


def solve_reference(p: np.ndarray, z0=(0.0, 1.0), *, rtol: float = 1e-10,
                    atol: float = 1e-13) -> ReferenceSolution:
    """Solve the rod for the parameter vector ``p`` (ordered as :data:`ROD_INPUTS`)."""
    q = dict(zip(ROD_INPUTS, (float(v) for v in p)))
    L = q["L"]
    step_at = min(max(L - q["notch_length"], 0.0), L)
    sheath_end = min(max(q["l_sheath"], 0.0), L)
    bounds = [0.0, min(step_at, sheath_end), max(step_at, sheath_end), L]
    F_tip = (q["g_x"] * q["w_s"] * q["h_over"], q["g_y"] * q["w_s"] * q["h_over"])
    F_s = q["F_smooth"]

    def eps(T):
        x = (T - q["F_pl"]) / F_s
        softplus = max(x, 0.0) + math.log1p(math.exp(-abs(x)))
        return T / q["EA"] + (1.0 / q["EA_pl"] - 1.0 / q["EA"]) * F_s * softplus

    def segment_rhs(EI, d, mask):
        def rhs(s, X):
            _, _, theta, M_w, _, _, T = X
            u = _invert(T * d + M_w, EI, mask * q["M_c"], mask * q["EI_m"])
            weight = q["w_c"] * (L - s) + q["w_s"] * max(sheath_end - s, 0.0)
            N_x, N_y = F_tip[0] + q["g_x"] * weight, F_tip[1] + q["g_y"] * weight
            return [math.sin(theta), math.cos(theta), u,
                    -math.cos(theta) * N_x + math.sin(theta) * N_y, d * u, eps(T),
                    -q["mu"] * T * abs(u)]
        return rhs

    def shoot(z, dense=False):
        X = np.array([0.0, 0.0, 0.0, z[0], 0.0, 0.0, z[1]])
        pieces = []
        for k in range(3):
            a, b = bounds[k], bounds[k + 1]
            if b - a <= 0.0:
                continue
            mid = 0.5 * (a + b)
            notched = mid > L - q["notch_length"]
            EI = q["EI_n"] if notched else q["EI_p"]
            d = q["d_n"] if notched else q["d_p"]
            mask = 1.0 if mid < sheath_end else 0.0
            sol = solve_ivp(segment_rhs(EI, d, mask), (a, b), X, method="DOP853", rtol=rtol,
                            atol=atol, dense_output=dense)
            X = sol.y[:, -1]
            if dense:
                pieces.append(sol)
        theta_L, M_w_L = X[2], X[3]
        M_tip = 0.5 * q["h_over"] * (math.cos(theta_L) * F_tip[0] - math.sin(theta_L) * F_tip[1])
        T_p = z[1]
        c = q["delta"] - X[4] - X[5] - (q["path"] - L) * eps(T_p) - q["c_drive"] * T_p
        res = np.array([(M_w_L - M_tip) * 1e3, T_p - max(0.0, T_p + q["K_ref"] * c)])
        return res, X, pieces

    sol = root(lambda z: shoot(z)[0], np.asarray(z0, float), method="hybr", tol=1e-13)
    res, X, pieces = shoot(sol.x, dense=True)
    s = np.concatenate([np.linspace(pc.t[0], pc.t[-1], 50) for pc in pieces]) if pieces else np.zeros(1)
    xy = (np.concatenate([pc.sol(np.linspace(pc.t[0], pc.t[-1], 50))[:2].T for pc in pieces])
          if pieces else np.zeros((1, 2)))
    converged = bool(abs(res[0]) < 1e-9 and abs(res[1]) < 1e-8)   # 1e-12 N m, 1e-8 N
    return ReferenceSolution(sol.x, np.array(X[:2]), float(X[2]), float(X[6]), converged, s, xy)
