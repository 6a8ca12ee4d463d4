"""Planar quasi-static Kirchhoff rod of the catheter, tendon and pressurised sheath, as CasADi Functions.

All values in SI units (m, N, N m, Pa, rad). The bending plane's frame: origin at the base, ``y``
along the base tangent, ``x`` toward the tendon; ``theta`` is the tangent's angle from ``y`` toward
``x``; a moment is positive when it bends toward ``+x``.

Equations (Kirchhoff rod with the tendon folded in, Rucker and Webster 2011, planar): cut the
catheter *and* the tendon together at arc length ``s``. The distal free body carries only external
loads (weight, the sheath overhang at the tip) and, at the cut, the rod's internal moment and the
tendon's pull ``T(s)`` at the lever arm ``d(s)``. Moment balance about the centreline point gives the
constitutive equation::

    EI(s) u + mask(s) M_sheath(u) = T(s) d(s) + M_w(s)                                   (R1)
    M_sheath(u) = M_c tanh(EI_m u / M_c),  M_c = c_col P r_s^3  (Comer-Levy collapse moment)   (R2)

with ``M_w(s)`` the moment of the distal external loads, which obeys ``M_w' = -cos(theta) N_x +
sin(theta) N_y`` with ``N(s)`` the external force distal of ``s`` (weight per length times the
in-plane gravity direction, plus the overhang's weight), and ``p' = (sin theta, cos theta)``,
``theta' = u``. ``M_sheath`` is odd (the robot is straight at zero pull), has the membrane stiffness
``EI_m`` at small curvature and saturates at the collapse moment: at higher pressure it resists
more. (R1) is solved for ``u`` by Newton's method from ``M / (EI + EI_m)``, which converges
monotonically because the left side is odd, increasing and concave for ``u > 0``.

Tendon: tension ``T_p`` at the base (the straight proximal path has no friction), capstan friction
in the curved lumen with memory: from node ``j`` to ``j + 1`` the tension stays at its previous
value ``T_prev`` where it can (stick) and is clipped to the capstan band
``T_j exp(-/+ mu |u_j| h)`` where it cannot (slip), so loading and unloading differ. Compatibility
of the tendon's length with the drive's displacement ``delta``::

    c = delta - int d u ds - int eps(T) ds - (path - L) eps(T_p) - c_drive T_p             (R3)
    eps(T) = T/EA + (1/EA_pl - 1/EA) F_s softplus((T - F_pl)/F_s)    (superelastic plateau)

and the tendon cannot push: ``T_p >= 0``, ``c <= 0``, ``T_p c = 0``. The residual is ``K_ref c``
(N); a Newton step that would make ``T_p`` negative is replaced by ``T_p = 0`` and a step in the base
moment alone, so a slack tendon is found exactly (converged when ``T_p = 0`` and ``c <= 0``). The rod is split into three segments at the stiffness
step (``L - notch_length``) and at the end of the sheath, so no RK4 step straddles a jump (when a
jump is absent, its segment halves the longer one instead: no segment is ever empty).

Shooting has two unknowns, the base moment ``m0 = M_w(0)`` and ``T_p``; the tip condition is
``M_w(L) = M_tip`` (moment of the sheath overhang's weight). One Function does a fixed number of
Newton iterations (AD Jacobian, explicit 2x2 solve) and returns the residual at the result, so the
caller repeats it until converged. Built once per grid size, then only evaluated.
"""

from __future__ import annotations

import casadi as ca

__all__ = ["ROD_INPUTS", "build_planar_rod", "sheath_moment_inverse"]

#: Names of the entries of the ``p`` input of the rod Functions, in order (all SI).
ROD_INPUTS = ("L", "l_sheath", "notch_length", "EI_p", "EI_n", "d_p", "d_n", "EA", "EA_pl", "F_pl",
              "F_smooth", "path", "c_drive", "mu", "M_c", "EI_m", "w_c", "w_s", "g_x", "g_y",
              "h_over", "delta", "K_ref")

#: Newton iterations for the curvature in (R1); from the monotone start 5 reach rounding level
#: over the twin's range (the tests check the residual on random cases).
_INVERSION_ITERATIONS = 5

#: Floor on the collapse moment (N m) so that P = 0 is an ordinary point of (R2).
_MC_FLOOR = 1e-15


def sheath_moment_inverse(moment, EI, M_c, EI_m, iterations=_INVERSION_ITERATIONS):
    """Curvature ``u`` with ``EI u + M_c tanh(EI_m u / M_c) = moment`` (CasADi or float)."""
    M_c = ca.fmax(M_c, _MC_FLOOR)
    u = moment / (EI + EI_m)            # below the root in magnitude: Newton climbs monotonically
    for _ in range(iterations):
        th = ca.tanh(EI_m * u / M_c)
        u = u - (EI * u + M_c * th - moment) / (EI + EI_m * (1.0 - th * th))
    return u


#: A jump closer than this (m) to an end of the rod, or to the other jump, is not a jump of its own.
_JUMP_EPS = 1e-9


def _segment_bounds(a, b, L):
    """Inner bounds of the three segments: at the jumps ``a`` (stiffness) and ``b`` (sheath end).

    A jump at an end of the rod (or on the other jump) is no jump; its share of the steps goes to
    halving the longer remaining segment (or thirds when there is no jump), so that no segment is
    empty and every node is distinct. Segment properties are taken at midpoints, so an extra split
    inside a uniform stretch changes nothing but the step size.
    """
    valid_a = ca.logic_and(a > _JUMP_EPS, a < L - _JUMP_EPS)
    valid_b = ca.logic_and(ca.logic_and(b > _JUMP_EPS, b < L - _JUMP_EPS),
                           ca.fabs(b - a) > _JUMP_EPS)
    c = ca.if_else(valid_a, a, b)                       # the one jump when there is one
    upper_longer = L - c > c
    one_1 = ca.if_else(upper_longer, c, 0.5 * c)
    one_2 = ca.if_else(upper_longer, 0.5 * (c + L), c)
    both = ca.logic_and(valid_a, valid_b)
    single = ca.logic_or(valid_a, valid_b)
    b1 = ca.if_else(both, ca.fmin(a, b), ca.if_else(single, one_1, L / 3.0))
    b2 = ca.if_else(both, ca.fmax(a, b), ca.if_else(single, one_2, 2.0 * L / 3.0))
    return b1, b2


def _softplus(x):
    return ca.fmax(x, 0.0) + ca.log1p(ca.exp(-ca.fabs(x)))


def build_planar_rod(n_steps: int, iterations: int = 3) -> dict[str, ca.Function]:
    """The rod's Functions for ``n_steps`` RK4 steps per segment (``3 n_steps + 1`` nodes).

    Returns a dict with

    - ``"solve"``: ``(z0, p, T_prev) -> (z, res, s, x, y, theta, u, T)``: ``iterations`` Newton
      iterations from ``z0 = [m0, T_p]``; ``res`` the residual at ``z`` (tip moment in N m,
      ``K_ref c`` in N); node arc lengths ``s`` and the shape, curvature and tension at the nodes.
    - ``"residual"``: ``(z, p, T_prev) -> res`` (for other solvers and tests).
    - ``"grid"``: ``p -> s`` (the node arc lengths, to map the tension memory before a solve).
    """
    if int(n_steps) < 1:
        raise ValueError(f"n_steps must be a positive integer, got {n_steps!r}")
    n = int(n_steps)
    nodes = 3 * n + 1
    p = ca.SX.sym("p", len(ROD_INPUTS))
    q = {name: p[i] for i, name in enumerate(ROD_INPUTS)}
    z = ca.SX.sym("z", 2)
    T_prev = ca.SX.sym("T_prev", nodes)

    L = q["L"]
    step_at = ca.fmin(ca.fmax(L - q["notch_length"], 0.0), L)
    sheath_end = ca.fmin(ca.fmax(q["l_sheath"], 0.0), L)
    b1, b2 = _segment_bounds(step_at, sheath_end, L)
    bounds = [0.0, b1, b2, L]
    F_tip_x = q["g_x"] * q["w_s"] * q["h_over"]
    F_tip_y = q["g_y"] * q["w_s"] * q["h_over"]

    def eps(T):
        F_s = q["F_smooth"]
        return (T / q["EA"] + (1.0 / q["EA_pl"] - 1.0 / q["EA"]) * F_s
                * _softplus((T - q["F_pl"]) / F_s))

    def external_force(s):
        weight = q["w_c"] * (L - s) + q["w_s"] * ca.fmax(sheath_end - s, 0.0)
        return F_tip_x + q["g_x"] * weight, F_tip_y + q["g_y"] * weight

    def rhs(s, X, T, EI, d, mask):
        theta, M_w = X[2], X[3]
        u = sheath_moment_inverse(T * d + M_w, EI, mask * q["M_c"], mask * q["EI_m"])
        N_x, N_y = external_force(s)
        dX = [ca.sin(theta), ca.cos(theta), u, -ca.cos(theta) * N_x + ca.sin(theta) * N_y,
              d * u, eps(T)]
        return dX, u

    def shoot(zz):
        X = [0.0, 0.0, 0.0, zz[0], 0.0, 0.0]   # x, y, theta, M_w, int d u, int eps
        T = zz[1]
        s_nodes, xs, ys, ths, us, Ts = [0.0], [0.0], [0.0], [0.0], [], [T]
        j = 0
        for k in range(3):
            start, end = bounds[k], bounds[k + 1]
            h = (end - start) / n
            mid = 0.5 * (start + end)
            notched = mid > L - q["notch_length"]
            EI = ca.if_else(notched, q["EI_n"], q["EI_p"])
            d = ca.if_else(notched, q["d_n"], q["d_p"])
            mask = ca.if_else(mid < sheath_end, 1.0, 0.0)
            for i in range(n):
                s = start + i * h
                k1, u_j = rhs(s, X, T, EI, d, mask)
                if k == 0 and i == 0:
                    us.append(u_j)
                band = ca.exp(q["mu"] * ca.fabs(u_j) * h)      # capstan over this step
                T_next = ca.fmin(ca.fmax(T_prev[j + 1], T / band), T * band)
                T_mid = 0.5 * (T + T_next)
                k2, _ = rhs(s + h / 2, [a + h / 2 * b for a, b in zip(X, k1)], T_mid, EI, d, mask)
                k3, _ = rhs(s + h / 2, [a + h / 2 * b for a, b in zip(X, k2)], T_mid, EI, d, mask)
                k4, u_end = rhs(s + h, [a + h * b for a, b in zip(X, k3)], T_next, EI, d, mask)
                X = [a + h / 6 * (b1_ + 2 * b2_ + 2 * b3_ + b4_)
                     for a, b1_, b2_, b3_, b4_ in zip(X, k1, k2, k3, k4)]
                T = T_next
                j += 1
                s_nodes.append(s + h)
                xs.append(X[0])
                ys.append(X[1])
                ths.append(X[2])
                _, u_node = rhs(s + h, X, T, EI, d, mask)
                us.append(u_node)
                Ts.append(T)
        theta_L, M_w_L = X[2], X[3]
        M_tip = 0.5 * q["h_over"] * (ca.cos(theta_L) * F_tip_x - ca.sin(theta_L) * F_tip_y)
        T_p = zz[1]
        c = (q["delta"] - X[4] - X[5] - (q["path"] - L) * eps(T_p) - q["c_drive"] * T_p)
        res = ca.vertcat(M_w_L - M_tip, q["K_ref"] * c)
        shape = [ca.vertcat(*v) for v in (s_nodes, xs, ys, ths, us, Ts)]
        return res, shape

    res_z, _ = shoot(z)
    residual = ca.Function("rod_residual", [z, p, T_prev], [res_z], ["z", "p", "T_prev"], ["res"])
    jac = ca.Function("rod_jacobian", [z, p, T_prev], [ca.jacobian(res_z, z), res_z],
                      ["z", "p", "T_prev"], ["J", "res"])

    zk = z
    for _ in range(int(iterations)):
        J, r = jac(zk, p, T_prev)
        det = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
        dz0 = (J[1, 1] * r[0] - J[0, 1] * r[1]) / det
        dz1 = (-J[1, 0] * r[0] + J[0, 0] * r[1]) / det
        full = zk - ca.vertcat(dz0, dz1)
        # a tendon cannot push: project onto T_p = 0 and solve the moment alone there
        slack = ca.vertcat(zk[0] - r[0] / J[0, 0], 0.0)
        zk = ca.if_else(full[1] < 0.0, slack, full)
    res_k, shape_k = shoot(zk)
    solve = ca.Function("rod_solve", [z, p, T_prev], [zk, res_k, *shape_k],
                        ["z0", "p", "T_prev"], ["z", "res", "s", "x", "y", "theta", "u", "T"])
    grid = ca.Function("rod_grid", [p], [shape_k[0]], ["p"], ["s"])
    return {"solve": solve, "residual": residual, "grid": grid}
