"""The Levenberg-Marquardt loop as one compiled CasADi Function (chunks of iterations per call).

The fitter's Python loop (:func:`mammobot_oc.identification.fitter._levenberg_marquardt`) makes one
call of the compiled normal-equations Function per iteration; at 2-3 parameters the Python work
around that call (solve, clip, tests, conversions) costs more than the call itself. Here the same
iteration, decision for decision, is a CasADi graph: the state (z, cost, gradient, Gauss-Newton
Hessian, damping mu and nu, flags and counters) goes in, the next state comes out, and a
``Function.conditional`` skips the work once the loop has stopped. :data:`CHUNK` iterations are
chained in one Function, generated as C and compiled (:mod:`.compiled`), so a fit costs a few
calls. The decisions are the Python loop's, so both give the same optimum to rounding (a test checks
it).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .compiled import compile_function

__all__ = ["CHUNK", "STOP_MESSAGES", "NOT_FINITE", "fused_chunk", "initial_state", "unpack"]

#: Iterations per call of the compiled Function.
CHUNK = 16

#: Termination codes of the state's ``code`` entry.
STOP_MESSAGES = {1: "step below xtol", 2: "zero residual",
                 3: "no further decrease (at optimum to machine precision)",
                 4: "predicted decrease below machine precision",
                 5: "projected gradient below gtol"}
#: Code of a start where the cost is not finite (not converged).
NOT_FINITE = 6

_TAIL = ("mu", "nu", "done", "iterations", "evaluations", "code", "started", "gtol_abs")


def _layout(n: int) -> dict[str, slice]:
    sizes = [("z", n), ("cost", 1), ("g", n), ("H", n * n)] + [(k, 1) for k in _TAIL]
    out, k = {}, 0
    for name, size in sizes:
        out[name] = slice(k, k + size)
        k += size
    out["size"] = k
    return out


def initial_state(z) -> np.ndarray:
    """The loop's state before its first call: only ``z`` (the first call evaluates the rest)."""
    n = len(z)
    state = np.zeros(_layout(n)["size"])
    state[:n] = z
    return state


def unpack(state: np.ndarray, n: int) -> dict:
    lay = _layout(n)
    out = {name: state[lay[name]] for name in ("z", "g")}
    out["H"] = state[lay["H"]].reshape(n, n, order="F")
    for name in ("cost",) + _TAIL:
        out[name] = float(state[lay[name]][0])
    return out


def _symbols(problem):
    n = len(problem.model.free)
    lay = _layout(n)
    state = ca.MX.sym("state", lay["size"])
    # tol = [xtol, gtol, max_iter]: the iteration limit is the Python loop's, not a chunk's
    lo, hi, tol = ca.MX.sym("lo", n), ca.MX.sym("hi", n), ca.MX.sym("tol", 3)
    return n, lay, [state, problem._p_ref, problem._data, problem._w, lo, hi, tol]


_NAMES_IN = ["state", "p_ref", "data", "w", "lo", "hi", "tol"]


def _start(problem) -> ca.Function:
    """First call: cost, gradient and Hessian at z, Marquardt's mu = 1e-3 max diag(H), nu = 2."""
    n, lay, args = _symbols(problem)
    state, p_ref, data, w, _, _, tol = args
    z = state[lay["z"]]
    cost, g, H = problem.normal_mx(z, p_ref, data, w)
    finite = ca.logic_and(cost == cost, ca.fabs(cost) < ca.inf)
    mu = 1e-3 * ca.fmax(ca.mmax(ca.diag(H)), 1e-300)
    nxt = ca.vertcat(z, cost, g, ca.vec(H), mu, 2.0, 1 - finite, 0.0, 1.0,
                     ca.if_else(finite, 0, NOT_FINITE), 1.0, tol[1] * ca.fmax(cost, 1e-300))
    return ca.Function(f"{problem.normal_mx.name()}_lm_start", args, [nxt], _NAMES_IN,
                       ["next_state"])


def _iterate(problem, relative_eps: float) -> ca.Function:
    n, lay, args = _symbols(problem)
    state, p_ref, data, w, lo, hi, tol = args
    xtol, gtol = tol[0], state[lay["gtol_abs"]]
    z, cost, g = state[lay["z"]], state[lay["cost"]], state[lay["g"]]
    H = ca.reshape(state[lay["H"]], n, n)
    mu, nu = state[lay["mu"]], state[lay["nu"]]
    iterations, evaluations = state[lay["iterations"]], state[lay["evaluations"]]

    # active set, Marquardt scaling and the damped Gauss-Newton step (as the Python loop)
    free = 1 - ca.logic_or(ca.logic_and(z <= lo, g > 0), ca.logic_and(z >= hi, g < 0))
    dH = ca.diag(H)
    diag = ca.fmax(dH, 1e-12 * ca.fmax(ca.mmax(dH), 1e-300))
    M = ca.diag(free)
    A = M @ (H + mu * ca.diag(diag)) @ M + ca.diag(1 - free)
    step = ca.solve(A, -free * g, "qr")
    z_new = ca.fmin(ca.fmax(z + step, lo), hi)
    s = z_new - z
    predicted = -(ca.dot(g, s) + 0.5 * ca.dot(s, H @ s))
    stop_pred = ca.logic_and(predicted >= 0, predicted <= relative_eps * cost)

    cost_new, g_new, H_new = problem.normal_mx(z_new, p_ref, data, w)
    finite = ca.logic_and(cost_new == cost_new, ca.fabs(cost_new) < ca.inf)
    accept = ca.logic_and(ca.logic_and(finite, cost_new <= cost), predicted > 0)
    accept = ca.logic_and(accept, 1 - stop_pred)
    rho = (cost - cost_new) / ca.if_else(predicted > 0, predicted, 1.0)
    mu_accept = mu * ca.fmax(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
    step_small_new = ca.mmax(ca.fabs(s)) <= xtol * (1.0 + ca.mmax(ca.fabs(z_new)))
    step_small_old = ca.mmax(ca.fabs(s)) <= xtol * (1.0 + ca.mmax(ca.fabs(z)))

    z_next = ca.if_else(accept, z_new, z)
    cost_next = ca.if_else(accept, cost_new, cost)
    g_next = ca.if_else(accept, g_new, g)
    H_next = ca.if_else(accept, H_new, H)
    mu_next = ca.if_else(stop_pred, mu, ca.if_else(accept, mu_accept, mu * nu))
    nu_next = ca.if_else(stop_pred, nu, ca.if_else(accept, 2.0, 2.0 * nu))
    code = ca.if_else(stop_pred, 4,
                      ca.if_else(accept, ca.if_else(step_small_new, 1,
                                                    ca.if_else(cost_new == 0, 2, 0)),
                                 ca.if_else(ca.logic_or(step_small_old, mu_next > 1e30), 3, 0)))
    pg = z_next - ca.fmin(ca.fmax(z_next - g_next, lo), hi)
    code = ca.if_else(code == 0, ca.if_else(ca.mmax(ca.fabs(pg)) <= gtol, 5, 0), code)
    z_next = ca.if_else(stop_pred, z, z_next)
    done = ca.logic_or(code > 0, iterations + 1 >= tol[2])
    nxt = ca.vertcat(z_next, cost_next, g_next, ca.vec(H_next), mu_next, nu_next, done,
                     iterations + 1, evaluations + ca.if_else(stop_pred, 0, 1), code, 1.0, gtol)
    return ca.Function(f"{problem.normal_mx.name()}_lm", args, [nxt], _NAMES_IN, ["next_state"])


def fused_chunk(problem, relative_eps: float) -> ca.Function | None:
    """:data:`CHUNK` iterations as one compiled Function, or ``None`` without a C compiler."""
    iterate = _iterate(problem, relative_eps)
    n_in = iterate.n_in()
    symbols = [ca.MX.sym(iterate.name_in(i), iterate.sparsity_in(i)) for i in range(n_in)]
    keep = ca.Function(f"{iterate.name()}_keep", symbols, [symbols[0]], iterate.name_in(),
                       ["next_state"])
    # index 0 -> start, 1 -> iterate, otherwise (the loop has stopped) -> keep the state; only
    # the chosen branch is evaluated
    step = ca.Function.conditional(f"{iterate.name()}_cond", [_start(problem), iterate], keep)
    lay = _layout(len(problem.model.free))
    state = symbols[0]
    for _ in range(CHUNK):
        started, done = state[lay["started"].start], state[lay["done"].start]
        index = ca.if_else(started == 0, 0, ca.if_else(done == 0, 1, 2))
        state = step(index, state, *symbols[1:])
    chunk = ca.Function(f"{iterate.name()}_chunk{CHUNK}", symbols, [state], iterate.name_in(),
                        ["next_state"])
    return compile_function(chunk)
