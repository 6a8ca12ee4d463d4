"""The pressurised sheath: collapse moment and the shape of a sheath-only overhang.

All values in SI units (m, N, Pa, N m). Inflated-beam law (Comer-Levy): wrinkling starts at the
moment (pi/2) P r_s^3 and the tube collapses (kinks) at ``M_c = pi P r_s^3``; the twin's smooth
law ``M = M_c tanh(EI_m u / M_c)`` (see :mod:`mammobot_oc.twin.rod`) has the membrane stiffness
``EI_m`` at small curvature and saturates at ``M_c``.

When the sheath tip leads the catheter tip, the sheath-only distal segment continues the catheter's
tangent and droops under the weight of its saline. Its curvature at distance ``sigma`` from its root
follows from the moment of the weight beyond ``sigma`` (lever arms taken along the straight
overhang: the overhang is mm to cm long and droops little unless it collapses). If that moment
reaches ``M_c`` the overhang kinks at its root and hangs along gravity.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["collapse_moment", "overhang_shape", "OVERHANG_NODES", "COLLAPSE_FRACTION"]

#: Nodes of the overhang polyline.
OVERHANG_NODES = 9

#: The overhang counts as collapsed once its root moment reaches this fraction of M_c: beyond it the
#: tanh law's inverse (atanh) grows without bound and the tube is kinked in practice.
COLLAPSE_FRACTION = 0.98


def collapse_moment(pressure: float, r_s: float, coefficient: float = math.pi) -> float:
    """Collapse moment ``coefficient * P * r_s^3`` (N m); zero for a flaccid sheath (P <= 0)."""
    return coefficient * max(pressure, 0.0) * r_s ** 3


def overhang_shape(root: np.ndarray, tangent: np.ndarray, length: float, weight_per_length: float,
                   gravity: np.ndarray, M_c: float, EI_m: float) -> tuple[np.ndarray, bool]:
    """Polyline of a sheath-only overhang (``OVERHANG_NODES x 3``) and whether it collapsed.

    ``root`` is the catheter tip, ``tangent`` its unit tangent, ``gravity`` the unit gravity
    direction (zero vector for no weight).
    """
    root = np.asarray(root, float)
    t0 = np.asarray(tangent, float) / np.linalg.norm(tangent)
    sigma = np.linspace(0.0, max(length, 0.0), OVERHANG_NODES)
    if length <= 0.0:
        return np.tile(root, (OVERHANG_NODES, 1)), False
    g = np.asarray(gravity, float)
    g_perp = g - np.dot(g, t0) * t0
    g_perp_norm = float(np.linalg.norm(g_perp))
    root_moment = weight_per_length * g_perp_norm * length ** 2 / 2.0
    if M_c <= 0.0 or root_moment >= COLLAPSE_FRACTION * M_c:
        hang = g / np.linalg.norm(g) if np.linalg.norm(g) > 0 else t0
        return root + sigma[:, None] * hang[None, :], True
    if g_perp_norm == 0.0 or EI_m == 0.0:
        return root + sigma[:, None] * t0[None, :], False
    normal = g_perp / g_perp_norm
    moment = weight_per_length * g_perp_norm * (length - sigma) ** 2 / 2.0
    curvature = (M_c / EI_m) * np.arctanh(moment / M_c)         # inverse of M_c tanh(EI_m u / M_c)
    angle = np.concatenate([[0.0], np.cumsum(0.5 * (curvature[1:] + curvature[:-1]) * np.diff(sigma))])
    direction = np.cos(angle)[:, None] * t0[None, :] + np.sin(angle)[:, None] * normal[None, :]
    steps = 0.5 * (direction[1:] + direction[:-1]) * np.diff(sigma)[:, None]
    return root + np.vstack([np.zeros(3), np.cumsum(steps, axis=0)]), False
