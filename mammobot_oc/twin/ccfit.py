"""Best constant-curvature fit of a planar centreline (the twin's ``curvature_fit``).

All values in SI units (m, 1/m). The arc starts at the base tangent to ``y`` and has the
centreline's length; its curvature minimises the integral over arc length of the squared distance
between the centreline and the arc's point at the same arc length (trapezoid weights, so the result
does not depend on how the nodes are spaced; Gauss-Newton in one unknown).
"""

from __future__ import annotations

import numpy as np

__all__ = ["cc_points", "fit_cc_curvature"]


def cc_points(s: np.ndarray, kappa: float) -> tuple[np.ndarray, np.ndarray]:
    """Points ``(x, y)`` at arc lengths ``s`` of the CC arc of curvature ``kappa`` (smooth at 0)."""
    a = kappa * np.asarray(s, float)
    # (1 - cos a)/kappa = s (a/2) sinc^2(a/2pi), sin(a)/kappa = s sinc(a/pi), numpy's sinc(x) = sin(pi x)/(pi x)
    return s * (a / 2.0) * np.sinc(a / (2.0 * np.pi)) ** 2, s * np.sinc(a / np.pi)


def fit_cc_curvature(s: np.ndarray, x: np.ndarray, y: np.ndarray, kappa0: float | None = None,
                     iterations: int = 8) -> float:
    """Curvature of the CC arc closest (least squares over arc length) to the planar centreline."""
    s, x, y = (np.asarray(v, float) for v in (s, x, y))
    length = float(s[-1])
    if length <= 0.0:
        return 0.0
    if kappa0 is None:
        kappa0 = 2.0 * x[-1] / max(x[-1] ** 2 + y[-1] ** 2, 1e-30)   # the tip's CC inverse
    kappa = float(kappa0)
    step = 1e-6 / length
    weight = np.zeros_like(s)                       # trapezoid weights of the arc-length integral
    weight[1:] += 0.5 * np.diff(s)
    weight[:-1] += 0.5 * np.diff(s)
    for _ in range(iterations):
        cx, cy = cc_points(s, kappa)
        px, py = cc_points(s, kappa + step)
        mx, my = cc_points(s, kappa - step)
        jx, jy = (px - mx) / (2 * step), (py - my) / (2 * step)
        rx, ry = x - cx, y - cy
        denom = float(np.dot(weight * jx, jx) + np.dot(weight * jy, jy))
        if denom == 0.0:
            break
        delta = float(np.dot(weight * jx, rx) + np.dot(weight * jy, ry)) / denom
        kappa += delta
        if abs(delta) < 1e-12 * max(1.0, abs(kappa)):
            break
    return kappa
