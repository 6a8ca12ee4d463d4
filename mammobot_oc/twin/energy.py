"""A second, variational formulation of the twin's planar rod: minimum of the total potential energy.

All values in SI units. Where :mod:`mammobot_oc.twin.rod` integrates the force and moment balance by
shooting, this module discretises the tangent angle ``theta`` at nodes (finite elements of constant
curvature, midpoint positions) and minimises::

    U(theta) = sum_k h_k [ 1/2 EI_k u_k^2 + mask_k (M_c^2 / EI_m) log cosh(EI_m u_k / M_c) ]
               - sum_k h_k w_k g . p_mid_k  +  1/2 K (delta - sum_k d_k u_k h_k)^2

(bending, sheath (the integral of (R2)), weight, tendon of stiffness ``K = 1 / (path / EA +
c_drive)``). Its stationarity conditions are the rod's equilibrium, reached by a different road, so
agreement with the shooting solution is the "two independent formulations" check of PHYSICS.md.
Scope: frictionless, linear taut tendon (no plateau), no overhang. The error is O(h^2).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from scipy.optimize import minimize

from .rod import ROD_INPUTS

__all__ = ["solve_energy", "EnergySolution"]


class EnergySolution:
    """Nodes ``x``, ``y``, ``theta`` of the minimiser, tendon tension and the optimiser's result."""

    def __init__(self, x, y, theta, tension, result):
        self.x, self.y, self.theta, self.tension, self.result = x, y, theta, tension, result
        self.tip = np.array([x[-1], y[-1]])


def _logcosh(x):
    a = ca.fabs(x)
    return a + ca.log1p(ca.exp(-2.0 * a)) - np.log(2.0)


def solve_energy(p: np.ndarray, elements_per_segment: int = 100) -> EnergySolution:
    """Minimise the discretised energy for the rod input vector ``p`` (:data:`ROD_INPUTS` order)."""
    q = dict(zip(ROD_INPUTS, (float(v) for v in p)))
    if q["h_over"] != 0.0:
        raise ValueError("solve_energy covers no sheath overhang (h_over must be 0)")
    L = q["L"]
    step_at = min(max(L - q["notch_length"], 0.0), L)
    sheath_end = min(max(q["l_sheath"], 0.0), L)
    bounds = [0.0, min(step_at, sheath_end), max(step_at, sheath_end), L]
    h, EI, d, mask, w = [], [], [], [], []
    for a, b in zip(bounds[:-1], bounds[1:]):
        if b - a <= 0.0:
            continue
        mid = 0.5 * (a + b)
        notched = mid > L - q["notch_length"]
        sheathed = mid < sheath_end
        for _ in range(elements_per_segment):
            h.append((b - a) / elements_per_segment)
            EI.append(q["EI_n"] if notched else q["EI_p"])
            d.append(q["d_n"] if notched else q["d_p"])
            mask.append(1.0 if sheathed else 0.0)
            w.append(q["w_c"] + (q["w_s"] if sheathed else 0.0))
    n = len(h)
    K = 1.0 / (q["path"] / q["EA"] + q["c_drive"])
    M_c = max(q["M_c"], 1e-15)
    theta = ca.SX.sym("theta", n)
    nodes = ca.vertcat(0.0, theta)
    energy, geometric = 0.0, 0.0
    px, py = 0.0, 0.0
    xs, ys = [0.0], [0.0]
    for k in range(n):
        u = (nodes[k + 1] - nodes[k]) / h[k]
        bar = 0.5 * (nodes[k] + nodes[k + 1])
        energy += h[k] * 0.5 * EI[k] * u ** 2
        if q["EI_m"] > 0.0 and mask[k] > 0.0:
            energy += h[k] * (M_c ** 2 / q["EI_m"]) * _logcosh(q["EI_m"] * u / M_c)
        mx, my = px + 0.5 * h[k] * ca.sin(bar), py + 0.5 * h[k] * ca.cos(bar)
        energy -= h[k] * w[k] * (q["g_x"] * mx + q["g_y"] * my)
        geometric += d[k] * u * h[k]
        px, py = px + h[k] * ca.sin(bar), py + h[k] * ca.cos(bar)
        xs.append(px)
        ys.append(py)
    stretch = q["delta"] - geometric
    energy += 0.5 * K * stretch ** 2
    grad = ca.gradient(energy, theta)
    hess = ca.jacobian(grad, theta)
    f = ca.Function("U", [theta], [energy, grad])
    H = ca.Function("H", [theta], [hess])
    shape = ca.Function("shape", [theta], [ca.vertcat(*xs), ca.vertcat(*ys), K * stretch])
    res = minimize(lambda t: [np.asarray(v).ravel() for v in f(t)][0][0],
                   np.zeros(n), jac=lambda t: np.asarray(f(t)[1]).ravel(),
                   hess=lambda t: np.asarray(H(t)), method="trust-exact",
                   options={"gtol": 1e-11, "maxiter": 500})
    x, y, T = (np.asarray(v).ravel() for v in shape(res.x))
    return EnergySolution(x, y, np.concatenate([[0.0], res.x]), float(T[0]), res)
