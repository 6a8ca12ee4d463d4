"""The MPC's optimal-control problem, built once with CasADi; only parameters change per cycle.

Multiple shooting over ``N`` duty cycles, variables in millimetres (scaled to about 0.1-100), ordered
stage by stage as fatrop's structure detection needs::

    w = (x_0, v_0, x_1, v_1, ..., x_{N-1}, v_{N-1}, x_N),   v_k = (du_l, du_d, s)    [mm]

with ``x = (l, d, delta_s)`` (:mod:`.mpc_model`) and ``s >= 0`` the slack of the alignment constraint.
Cost (tip errors in mm, ``w_y`` the output-disturbance estimate, ``r_k`` the previewed reference)::

    J = sum_{k<N} [ q |tip(x_k) + w_y - r_k|^2 + r_l du_l^2 + r_d du_d^2 + c1 s_k + c2 s_k^2 ]
        + q_N |tip(x_N) + w_y - r_N|^2

Constraints: ``x_0`` = the measured state; the dynamics; per-cycle increments within the executor's
limits (``insert_per_cycle_m``, ``tendon_per_cycle_m``: simple bounds); catheter length and tendon
within their ranges and the insertion servo within its travel (``l_k + travel offset``); the lead
after each cycle within the alignment threshold, ``|delta_s + rho du_l| <= threshold + s`` (soft:
the robot must not stop because the sheath drifted; the slack is reported).

The cost is a sum of squares and every constraint is linear, so the Gauss-Newton matrix ``J_r' J_r``
is the whole Lagrangian Hessian save the residual curvature; it is positive semidefinite by
construction and is handed to every solver (``hess_lag``), so qrqp needs no convexification and
ipopt no inertia correction. Solvers (:data:`SOLVERS`): ``ipopt``, ``fatrop``, ``sqpmethod`` (qrqp
QPs, Gauss-Newton SQP to convergence) and ``rti`` (one Gauss-Newton SQP step per cycle from the
shifted previous solution, the real-time iteration). Each is warm-started from the shifted previous
solution (:meth:`MpcProblem.shift`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import tempfile
import time
from typing import Mapping, Sequence

import casadi as ca
import numpy as np

from .mpc_model import NU, NX, PredictionModel

__all__ = ["SOLVERS", "MpcWeights", "MpcBounds", "MpcSolution", "MpcProblem", "MpcError",
           "ramp_reference", "target_configuration"]

#: Solvers every problem can be built with.
SOLVERS = ("ipopt", "fatrop", "sqpmethod", "rti")

MM = 1e3          # metres -> millimetres in the scaled problem
#: A plan that leaves a bound by more than this (mm; 1e-6 mm = 1 nm, far below a servo tick, far
#: above the solvers' converged feasibility) is a failed solve, whatever the solver's status.
FEASIBILITY_TOL_MM = 1e-6
#: Diagonal added to the Gauss-Newton matrix (1/mm^2; the tip weights are about 1).
HESSIAN_REGULARISATION = 1e-6
NV = NU + 1       # inputs and the alignment slack per stage


class MpcError(RuntimeError):
    """The MPC cannot be built or used as asked (one line naming what and where)."""


@dataclasses.dataclass(frozen=True)
class MpcWeights:
    """Cost weights of the scaled problem (tip error and increments in mm)."""

    tip: float = 1.0                 # q   [1/mm^2]
    terminal: float = 10.0           # q_N [1/mm^2]
    insert: float = 0.02             # r_l [1/mm^2]
    tendon: float = 0.2              # r_d [1/mm^2]
    slack_linear: float = 100.0      # c1  [1/mm]: exact penalty, larger than any error's gradient
    slack_quadratic: float = 100.0   # c2  [1/mm^2]

    def vector(self) -> np.ndarray:
        return np.array([self.tip, self.terminal, self.insert, self.tendon, self.slack_linear,
                         self.slack_quadratic], float)


@dataclasses.dataclass(frozen=True)
class MpcBounds:
    """The executor's limits as the problem uses them (SI, from ``ActuatorLimits``)."""

    insert_per_cycle_m: float
    tendon_per_cycle_m: float
    catheter_length_range_m: tuple[float, float]
    tendon_range_m: tuple[float, float]
    insert_travel_range_m: tuple[float, float]
    align_threshold_m: float

    @classmethod
    def from_limits(cls, limits, align_threshold_m: float) -> "MpcBounds":
        """From an ``ActuatorLimits`` (field names of the executor contract)."""
        return cls(insert_per_cycle_m=float(limits.insert_per_cycle_m),
                   tendon_per_cycle_m=float(limits.tendon_per_cycle_m),
                   catheter_length_range_m=tuple(map(float, limits.catheter_length_range_m)),
                   tendon_range_m=tuple(map(float, limits.tendon_range_m)),
                   insert_travel_range_m=tuple(map(float, limits.insert_travel_range_m)),
                   align_threshold_m=float(align_threshold_m))


@dataclasses.dataclass(frozen=True)
class MpcSolution:
    """One solve: the first move, the predicted tips, and the solver's statistics."""

    solver: str
    success: bool
    status: str
    iterations: int
    solve_s: float
    cost: float
    slack_m: float                     # largest alignment slack over the horizon
    violation_mm: float                # largest bound or constraint violation of the plan [mm]
    inputs_m: np.ndarray               # (N, 2) planned increments [m]
    states: np.ndarray                 # (N + 1, 3) planned states [m]
    #: ``(w, p) -> tips [mm]``: the planned tips are evaluated when first asked for (a CasADi
    #: call is tens of microseconds, and most cycles never look at them)
    tips_function: object = dataclasses.field(default=None, repr=False, compare=False)
    plan: tuple = dataclasses.field(default=(), repr=False, compare=False)

    @property
    def first_move(self) -> np.ndarray:
        return self.inputs_m[0]

    @property
    def predicted_tips_m(self) -> np.ndarray:
        """``(N + 1, 2)`` planned tips including the disturbance [m]."""
        cached = self.__dict__.get("_tips")
        if cached is None:
            cached = np.asarray(self.tips_function(*self.plan)).T / MM
            object.__setattr__(self, "_tips", cached)
        return cached

    def to_dict(self) -> dict:
        return {"solver": self.solver, "success": self.success, "status": self.status,
                "iterations": self.iterations, "solve_ms": 1e3 * self.solve_s, "cost": self.cost,
                "slack_mm": 1e3 * self.slack_m, "violation_mm": self.violation_mm,
                "move_insert_mm": 1e3 * float(self.inputs_m[0, 0]),
                "move_tendon_mm": 1e3 * float(self.inputs_m[0, 1])}


_SOLVER_CACHE: dict[str, ca.Function] = {}

#: Statuses that end a solve at a usable point although the plugin does not call them success:
#: sqpmethod stops with "search direction too small" at a stationary point whose step is below
#: ``min_step_size``; the real-time iteration takes one step by design; ipopt's "acceptable" level.
#: Every solution is checked for feasibility afterwards (:meth:`MpcProblem.violation`).
_ACCEPTED = {"sqpmethod": ("Search_Direction_Becomes_Too_Small",),
             "rti": ("Maximum_Iterations_Exceeded", "Search_Direction_Becomes_Too_Small"),
             "ipopt": ("Solved_To_Acceptable_Level",)}


def _problem_key(prediction: PredictionModel, horizon: int, solver: str, jit: bool,
                 options: Mapping) -> str:
    model = prediction.model
    text = repr((model.name, model.free, model.params, prediction.settings, prediction.lever,
                 horizon, solver, jit, sorted(options.items(), key=str)))
    return hashlib.sha1(text.encode()).hexdigest()[:16]


class MpcProblem:
    """The receding-horizon problem on a :class:`PredictionModel`, built once per (model, N, solver).

    Parameters
    ----------
    prediction
        The prediction model.
    horizon
        Number of duty cycles ``N`` (10-40 is the useful range).
    solver
        One of :data:`SOLVERS`.
    jit
        Compile the problem's functions to C with the system compiler (once per problem and
        process, cached by a key of the model, horizon and solver).
    max_iter
        Iteration cap of the full solvers (``rti`` always takes one).
    solver_options
        Extra options handed to ``casadi.nlpsol``.

    Parameters set per solve (:meth:`solve`): the measured state, the disturbance estimate, the
    reference over the horizon, the pressure, the model's free parameters, the lead drift ``rho``,
    the weights, the bounds (from the executor's limits) and the servo travel offset.
    """

    def __init__(self, prediction: PredictionModel, horizon: int = 20, solver: str = "sqpmethod",
                 *, jit: bool = False, max_iter: int = 50, solver_options: Mapping | None = None):
        if solver not in SOLVERS:
            raise MpcError(f"unknown MPC solver {solver!r}; choose one of {', '.join(SOLVERS)}")
        if not (isinstance(horizon, int) and 1 <= horizon <= 200):
            raise MpcError(f"MPC horizon must be an integer in 1..200, got {horizon!r}")
        self.prediction = prediction
        self.horizon = N = horizon
        self.solver_name = solver
        self.jit = bool(jit)
        self.max_iter = int(max_iter)
        self.n_params = prediction.n_params
        self._build_nlp()
        self.n_w = self._w.numel()
        self._xi, self._vi = self._make_index()
        self._g_kind_index = {kind: np.array([i for i, k in enumerate(self._g_kinds) if k == kind],
                                             int) for kind in ("eq", "travel", "lead_hi", "lead_lo")}
        self._xi_flat = self._xi.ravel()
        self._x0_index = self._xi[0]
        self._move_index = self._vi[:, :NU].ravel()
        self._shift_src = np.concatenate([self._xi[1:].ravel(), self._xi[N],
                                          self._vi[1:].ravel()])
        self._shift_dst = np.concatenate([self._xi[:N].ravel(), self._xi[N],
                                          self._vi[:N - 1].ravel()])
        options = dict(solver_options or {})
        key = _problem_key(prediction, N, solver, self.jit, {**options, "max_iter": max_iter})
        self.key = key
        if key not in _SOLVER_CACHE:
            _SOLVER_CACHE[key] = self._make_solver(options)
        self.solver = _SOLVER_CACHE[key]
        self._warm: dict | None = None
        self._robust: ca.Function | None = None

    @property
    def robust_solver(self) -> ca.Function:
        """The same problem with the interior-point QP solver hpipm (sqpmethod and rti only;
        built when first needed, never compiled). qrqp, the fast active-set default, now and
        then stops on a degenerate QP of this problem with a step outside the bounds while
        reporting convergence (|pr| 1.1 mm); hpipm solves the same QP (measured on the failing
        cases of the sim rig), at about twice qrqp's time, so it is the retry, not the default."""
        if self._robust is None:
            if self.solver_name not in ("sqpmethod", "rti"):
                self._robust = self.solver
            else:
                key = self.key + "-hpipm"
                if key not in _SOLVER_CACHE:
                    _SOLVER_CACHE[key] = self._make_solver(
                        {"qpsol": "hpipm", "qpsol_options": {"error_on_fail": False}}, jit=False)
                self._robust = _SOLVER_CACHE[key]
        return self._robust

    # ------------------------------------------------------------------ NLP
    def _build_nlp(self):
        N, pm = self.horizon, self.prediction
        sym = ca.SX
        xs = [sym.sym(f"x{k}", NX) for k in range(N + 1)]
        vs = [sym.sym(f"v{k}", NV) for k in range(N)]
        # parameters
        w_y = sym.sym("w_y", 2)                   # mm
        ref = sym.sym("ref", 2, N + 1)            # mm
        P = sym.sym("P")                          # Pa (gauge)
        mp = sym.sym("model_params", self.n_params)
        rho = sym.sym("rho")
        wts = sym.sym("weights", 6)
        travel_offset = sym.sym("travel_offset")  # mm: insertion travel minus l / eta
        w_k = sym.sym("w_k")                      # 1/m: curvature disturbance
        eta = sym.sym("eta")                      # growth per commanded insertion
        p = ca.vertcat(w_y, ca.vec(ref), P, mp, rho, wts, travel_offset, w_k, eta)
        q, q_n, r_l, r_d, c1, c2 = (wts[i] for i in range(6))

        def tip_mm(x):
            return MM * pm.tip_disturbed(x / MM, P, mp, w_k) + w_y

        residuals, linear_cost, g = [], 0, []
        self._g_kinds: list[str] = []
        for k in range(N):
            x, v = xs[k], vs[k]
            # dynamics first in each stage (fatrop reads the stage structure from this order)
            step = MM * pm.step(x / MM, v[:NU] / MM, rho, eta)
            g.append(xs[k + 1] - step)
            self._g_kinds += ["eq"] * NX
            if k > 0:   # x_0 is fixed by its bounds (fatrop reads an equality on x_0 as a gap)
                # the servo travel moves by the commanded insertion, l by eta of it
                g.append(x[0] / eta + travel_offset)
                self._g_kinds.append("travel")
            lead = x[2] + rho * v[0]
            g.append(ca.vertcat(lead - v[2], lead + v[2]))
            self._g_kinds += ["lead_hi", "lead_lo"]
            e = tip_mm(x) - ref[:, k]
            residuals += [ca.sqrt(q) * e, ca.sqrt(r_l) * v[0], ca.sqrt(r_d) * v[1],
                          ca.sqrt(c2) * v[2]]
            linear_cost += c1 * v[2]
        g.append(xs[N][0] / eta + travel_offset)
        self._g_kinds.append("travel")
        residuals.append(ca.sqrt(q_n) * (tip_mm(xs[N]) - ref[:, N]))

        w = []
        for k in range(N):
            w += [xs[k], vs[k]]
        w.append(xs[N])
        w = ca.vertcat(*w)
        res = ca.vertcat(*residuals)
        f = ca.sumsqr(res) + linear_cost
        g = ca.vertcat(*g)
        self._w, self._p, self._f, self._g, self._res = w, p, f, g, res
        self.n_g = g.numel()
        self._p_layout = {"w_y": 2, "ref": 2 * (N + 1), "P": 1,
                          "model_params": self.n_params, "rho": 1, "weights": 6,
                          "travel_offset": 1, "w_k": 1, "eta": 1}
        # Gauss-Newton Hessian of the Lagrangian: 2 J_r' J_r (the cost is |r|^2), constraints linear
        lam_f, lam_g = sym.sym("lam_f"), sym.sym("lam_g", self.n_g)
        J = ca.jacobian(res, w)
        # + a tiny Levenberg-Marquardt diagonal: the states' block of J' J is singular (the tip does
        # not depend on delta_s for most models, nor on d at l = 0), which qrqp's KKT factorisation
        # met as "singular" and answered with steps outside the bounds. It changes the step, not
        # the solution (a fixed point of the iteration has a zero step whatever the matrix).
        H = 2.0 * lam_f * (ca.mtimes(J.T, J) + HESSIAN_REGULARISATION * ca.DM.eye(w.numel()))
        # ipopt reads the upper triangle, sqpmethod the whole symmetric matrix
        self._hess = {"triu": ca.Function("nlp_hess_l", [w, p, lam_f, lam_g], [ca.triu(H)],
                                          ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]),
                      "full": ca.Function("nlp_hess_l", [w, p, lam_f, lam_g], [H],
                                          ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])}
        self._tips = ca.Function("tips", [w, p], [ca.horzcat(*[tip_mm(x) for x in xs])])
        self._g_fn = ca.Function("constraints", [w, p], [g])
        # one call after each solve for both (each Python-to-CasADi call costs tens of us)
        self._post = ca.Function("post", [w, p], [g, self._tips(w, p)])

    def _make_solver(self, extra: Mapping, jit: bool | None = None) -> ca.Function:
        jit = self.jit if jit is None else jit
        nlp = {"x": self._w, "p": self._p, "f": self._f, "g": self._g}
        opts: dict = {"print_time": False,
                      "hess_lag": self._hess["triu" if self.solver_name == "ipopt" else "full"]}
        if jit:
            # CasADi writes the generated C and the objects into the working directory unless told
            # otherwise: keep them in a private folder (they are loaded, then not needed)
            folder = tempfile.mkdtemp(prefix="mammobot-oc-mpc-jit-")
            opts.update({"jit": True, "compiler": "shell", "jit_cleanup": True,
                         "jit_name": "mpc_jit",
                         "jit_options": {"flags": ["-O2"], "verbose": False,
                                         "directory": folder}})
        name = self.solver_name
        if name == "ipopt":
            opts["ipopt"] = {"print_level": 0, "sb": "yes", "max_iter": self.max_iter,
                             "tol": 1e-6, "acceptable_tol": 1e-4, "acceptable_iter": 3,
                             "warm_start_init_point": "yes",
                             "warm_start_bound_push": 1e-9, "warm_start_mult_bound_push": 1e-9,
                             "mu_init": 1e-3, "hessian_constant": "no",
                             "linear_solver": "mumps"}
            plugin = "ipopt"
        elif name == "fatrop":
            opts.update({"structure_detection": "auto", "equality": [k == "eq" for k in self._g_kinds],
                         "fatrop": {"print_level": 0, "max_iter": self.max_iter, "tol": 1e-8,
                                    "mu_init": 1e-3}})
            opts.pop("hess_lag")   # fatrop assembles its own stage Hessians
            plugin = "fatrop"
        else:
            qp_opts = {"print_iter": False, "print_header": False, "print_info": False,
                       "error_on_fail": False}
            opts.update({"qpsol": "qrqp", "qpsol_options": qp_opts, "print_header": False,
                         "print_iteration": False, "print_status": False,
                         "error_on_fail": False, "max_iter": 1 if name == "rti" else self.max_iter,
                         "tol_pr": 1e-8, "tol_du": 1e-8, "min_step_size": 1e-12})
            if name == "rti":
                # the full Gauss-Newton step, no line search: every constraint is linear, so the
                # full step of one QP satisfies them all from any warm start, where a step cut
                # by the line search leaves a shifted plan that broke a bound still outside it
                # (most of the fallbacks of the first version: "plan violates a bound")
                opts["max_iter_ls"] = 0
            plugin = "sqpmethod"
        opts.update(extra)
        here = os.getcwd()
        try:
            if jit:
                os.chdir(folder)     # the generated C source is written to the working directory
            return ca.nlpsol(f"mpc_{name}_N{self.horizon}", plugin, nlp, opts)
        except RuntimeError as exc:
            raise MpcError(f"MPC solver {name!r} could not be built: {str(exc).splitlines()[-1]}") \
                from None
        finally:
            os.chdir(here)

    # ------------------------------------------------------------------ layout helpers
    def _index(self):
        return self._xi, self._vi

    def _make_index(self):
        N = self.horizon
        stride = NX + NV
        xi = np.array([[k * stride + j for j in range(NX)] for k in range(N)]
                      + [[N * stride + j for j in range(NX)]])
        vi = np.array([[k * stride + NX + j for j in range(NV)] for k in range(N)])
        return xi, vi

    def parameters(self, *, disturbance_m, reference_m, pressure_pa, model_params,
                   rho=0.0, weights: "MpcWeights" = None, travel_offset_m=0.0,
                   curvature_disturbance=0.0, eta=1.0) -> np.ndarray:
        """The parameter vector of one solve (SI in, scaled inside).

        ``disturbance_m``: output disturbance on the tip (2,) [m]; ``curvature_disturbance``
        [1/m] added to the model's curvature; ``eta``: growth per commanded insertion;
        ``travel_offset_m``: insertion servo travel minus ``l / eta`` at the measured state.
        """
        if not 0.0 < float(eta) < 10.0:
            raise MpcError(f"MPC growth efficiency eta must be in (0, 10), got {eta!r}")
        N = self.horizon
        ref = np.asarray(reference_m, float)
        if ref.shape == (2,):
            ref = np.tile(ref, (N + 1, 1))
        if ref.shape != (N + 1, 2):
            raise MpcError(f"MPC reference must have shape (2,) or ({N + 1}, 2), got {ref.shape}")
        weights = MpcWeights() if weights is None else weights
        parts = [MM * np.asarray(disturbance_m, float).ravel(),
                 (MM * ref.T).ravel(order="F"), [float(pressure_pa)],
                 self.prediction.params_vector(model_params), [float(rho)], weights.vector(),
                 [MM * float(travel_offset_m)], [float(curvature_disturbance)], [float(eta)]]
        p = np.concatenate([np.asarray(a, float).ravel() for a in parts])
        if not np.all(np.isfinite(p)):
            raise MpcError("MPC parameters contain a non-finite value (state, disturbance, "
                           "reference, pressure or model parameters)")
        return p

    def bounds(self, b: MpcBounds, x0_m, estimate_offset_m: float = 0.0):
        """Simple bounds on w (``x_0`` fixed at the measured state) and on g, from the limits.

        ``estimate_offset_m``: the insertion servo travel minus the executor's catheter length
        estimate; the servo-travel constraint then also keeps that estimate within its range."""
        xi, vi = self._xi, self._vi
        lbw = np.full(self.n_w, -np.inf)
        ubw = np.full(self.n_w, np.inf)
        lbw[xi[0]] = ubw[xi[0]] = MM * np.asarray(x0_m, float).ravel()
        lbw[xi[1:, 0]], ubw[xi[1:, 0]] = (MM * v for v in b.catheter_length_range_m)
        lbw[xi[1:, 1]], ubw[xi[1:, 1]] = (MM * v for v in b.tendon_range_m)
        lbw[vi[:, 0]], ubw[vi[:, 0]] = -MM * b.insert_per_cycle_m, MM * b.insert_per_cycle_m
        lbw[vi[:, 1]], ubw[vi[:, 1]] = -MM * b.tendon_per_cycle_m, MM * b.tendon_per_cycle_m
        lbw[vi[:, 2]], ubw[vi[:, 2]] = 0.0, np.inf
        lbg = np.zeros(self.n_g)
        ubg = np.zeros(self.n_g)
        thr = MM * b.align_threshold_m
        lo_t, hi_t = (MM * v for v in b.insert_travel_range_m)
        lo_t = max(lo_t, MM * (b.catheter_length_range_m[0] + estimate_offset_m))
        hi_t = min(hi_t, MM * (b.catheter_length_range_m[1] + estimate_offset_m))
        kinds = self._g_kind_index
        lbg[kinds["travel"]], ubg[kinds["travel"]] = lo_t, hi_t
        lbg[kinds["lead_hi"]], ubg[kinds["lead_hi"]] = -np.inf, thr
        lbg[kinds["lead_lo"]], ubg[kinds["lead_lo"]] = -thr, np.inf
        return lbw, ubw, lbg, ubg

    def initial_guess(self, x0_m) -> np.ndarray:
        """Cold start: hold the measured state over the horizon, no moves."""
        xi, vi = self._index()
        w = np.zeros(self.n_w)
        for k in range(self.horizon + 1):
            w[xi[k]] = MM * np.asarray(x0_m, float)
        return w

    def shift(self, w: np.ndarray, x0_m) -> np.ndarray:
        """The previous solution shifted one cycle (last move repeated as zero), re-anchored at x0."""
        xi, vi = self._xi, self._vi
        out = np.empty(self.n_w)
        out[self._shift_dst] = np.asarray(w, float)[self._shift_src]
        out[vi[-1]] = 0.0
        shift_by = MM * np.asarray(x0_m, float) - out[xi[0]]
        out[self._xi_flat] += np.tile(shift_by, self.horizon + 1)   # re-anchor on the measured state
        return out

    def violation(self, w: np.ndarray, p: np.ndarray, bounds: tuple, g=None) -> float:
        """Largest violation [mm] of the plan ``w`` against the bounds and constraints."""
        lbw, ubw, lbg, ubg = bounds
        g = np.asarray(self._g_fn(w, p)).ravel() if g is None else g
        return max(0.0, float((lbw - w).max()), float((w - ubw).max()),
                   float((lbg - g).max()), float((g - ubg).max()))

    def where_violated(self, w: np.ndarray, bounds: tuple, g: np.ndarray) -> str:
        """The bound or constraint a plan violates most, named (for the log)."""
        lbw, ubw, lbg, ubg = bounds
        vw = np.maximum(lbw - w, w - ubw)
        vg = np.maximum(lbg - g, g - ubg)
        if vw.max() >= vg.max():
            i = int(vw.argmax())
            stage, j = divmod(i, NX + NV)
            name = (("l", "d", "delta_s") + ("du_l", "du_d", "slack"))[j]
            return f"{name} at stage {stage}"
        i = int(vg.argmax())
        stage = sum(1 for k in self._g_kinds[:i] if k == "eq") // NX
        return f"{self._g_kinds[i]} near stage {stage}"

    def reset(self) -> None:
        """Forget the warm start (a new target from the retracted start)."""
        self._warm = None

    # ------------------------------------------------------------------ solve
    def solve(self, p: np.ndarray, bounds: tuple, *, shift: bool = True, guess_states=None,
              timer=time.perf_counter, robust: bool = False) -> MpcSolution:
        """Solve once (``p`` from :meth:`parameters`, ``bounds`` from :meth:`bounds`), warm-started
        from the previous solution, shifted by one cycle (``shift=False`` to iterate again on the
        same cycle, as repeated real-time iterations do). ``timer`` measures the solve (injectable
        for tests). ``guess_states`` ``(N + 1, 3)`` [m] is the cold start when there is no previous
        solution (default: hold the measured state). ``robust``: solve with
        :attr:`robust_solver` (the retry after a failed solve)."""
        solver = self.robust_solver if robust else self.solver
        lbw, ubw, lbg, ubg = bounds
        xi, vi = self._xi, self._vi
        x0_m = lbw[self._x0_index] / MM
        if self._warm is None:
            w0, lam_x0, lam_g0 = self.initial_guess(x0_m), np.zeros(self.n_w), np.zeros(self.n_g)
            if guess_states is not None:
                states = MM * np.asarray(guess_states, float)
                w0[self._xi_flat] = states.ravel()
                w0[self._move_index] = np.diff(states[:, :NU], axis=0).ravel()
        else:
            w0 = self.shift(self._warm["x"], x0_m) if shift else np.array(self._warm["x"])
            lam_x0, lam_g0 = self._warm["lam_x"], self._warm["lam_g"]
        w0 = np.clip(w0, lbw, ubw)
        t0 = timer()
        try:
            # positional call (x0, p, lbx, ubx, lbg, ubg, lam_x0, lam_g0) -> (x, f, g, lam_x,
            # lam_g, lam_p): no dictionaries built per call
            res = solver(w0, p, lbw, ubw, lbg, ubg, lam_x0, lam_g0)
            out = dict(zip(("x", "f", "g", "lam_x", "lam_g"), res))
            failed = None
        except RuntimeError as exc:
            out, failed = None, str(exc).splitlines()[-1] if str(exc) else "solver error"
        solve_s = timer() - t0
        stats = solver.stats()
        status = str(stats.get("return_status", "unknown")) if failed is None else failed
        iterations = int(stats.get("iter_count", -1) if stats.get("iter_count") is not None else -1)
        success = failed is None and (bool(stats.get("success", False))
                                      or status in _ACCEPTED.get(self.solver_name, ()))
        violation = float("nan")
        if out is None:
            w = w0
            cost = float("nan")
        else:
            w = out["x"].full().ravel()
            cost = float(out["f"])
            if np.all(np.isfinite(w)):
                self._warm = {"x": w, "lam_x": out["lam_x"].full().ravel(),
                              "lam_g": out["lam_g"].full().ravel()}
            else:
                success, status = False, "non-finite solution"
            # the constraints at the solution are the solver's own output "g"
            violation = self.violation(w, p, bounds, out["g"].full().ravel())
            if success and not violation <= FEASIBILITY_TOL_MM:
                success = False
                status = (f"{status}, but its plan violates a bound by {violation:.3g} mm "
                          f"({self.where_violated(w, bounds, out['g'].full().ravel())})")
        states = w[xi] / MM
        inputs = w[vi] / MM
        return MpcSolution(solver=self.solver_name, success=success, status=status,
                           iterations=iterations, solve_s=solve_s, cost=cost,
                           violation_mm=violation,
                           slack_m=float(inputs[:, 2].max()) if inputs.size else 0.0,
                           inputs_m=inputs[:, :NU], states=states, tips_function=self._tips,
                           plan=(w, p))


_CC_INVERSE = None


def target_configuration(prediction: PredictionModel, target_m, *, pressure_pa: float,
                         model_params, bounds: MpcBounds, fallback_d: float = 0.0,
                         delta_s_m: float = 0.0,
                         curvature_offset: float = 0.0,
                         report: dict | None = None) -> tuple[float, float]:
    """``(l*, d*)`` [m] of a tip: inverse CC (eq. 17, consistent) and the model's inverse at the
    curvature the model must give, ``kappa* - curvature_offset`` (the disturbance estimate).

    Both are clipped to the bounds' ranges; ``report`` (a dict), if given, gets ``clipped_d``:
    whether the model's ``d*`` lay beyond the tendon range (the tip is out of the corrected
    model's reach at that arc length)."""
    global _CC_INVERSE
    from ..models import cc_inverse_function
    if _CC_INVERSE is None:
        _CC_INVERSE = cc_inverse_function()
    target = np.asarray(target_m, float).ravel()[:2]
    p = prediction.params_vector(model_params)
    l_star, kappa_star, _ = (float(v) for v in _CC_INVERSE(max(target[0], 0.0),
                                                           max(target[1], 1e-6)))
    lo_l, hi_l = bounds.catheter_length_range_m
    lo_d, hi_d = bounds.tendon_range_m
    l_star = min(max(l_star, lo_l), hi_l)
    model = prediction.model
    extra = [delta_s_m] if model.has_delta_s else []
    try:
        l_t0 = float(model.inverse(kappa_star - curvature_offset, max(l_star, 1e-4), pressure_pa,
                                   *extra, p))
        d_star = l_star - l_t0 if np.isfinite(l_t0) else fallback_d
    except RuntimeError:
        d_star = fallback_d
    if report is not None:
        report["clipped_d"] = bool(d_star < lo_d - _CLIP_TOL_M or d_star > hi_d + _CLIP_TOL_M)
    return l_star, min(max(d_star, lo_d), hi_d)


#: A model ``d*`` this far beyond the tendon range counts as out of reach (a servo tick is ~5 um).
_CLIP_TOL_M = 1e-6


def _arrival_fractions(cycles: float, arrive: float) -> np.ndarray:
    """Fractions of a segment of ``cycles`` (in per-cycle limits) after 0, 1, ... cycles: at the
    limit, and the last cycle into the end at most ``arrive`` (a last step below half of it is
    merged into the one before)."""
    if arrive >= 1.0 or cycles <= 1.5 * arrive:
        n = max(1, int(math.ceil(cycles - 1e-9)))
        return np.minimum(np.arange(n + 1) / cycles, 1.0)
    n = max(1, int(math.ceil(cycles - arrive - 1e-9)))
    head = (cycles - arrive) / cycles
    return np.concatenate([head * np.arange(n + 1) / n, [1.0]])


def ramp_reference(prediction: PredictionModel, x0_m, targets_m, *, horizon: int,
                   pressure_pa: float, model_params, bounds: MpcBounds,
                   return_states: bool = False, curvature_offset: float = 0.0,
                   eta: float = 1.0, arrive_fraction: float = 1.0, report: dict | None = None):
    """A reachable reference toward one target or through a previewed path: ``(N + 1, 2)`` [m].

    ``targets_m``: one tip ``(2,)`` or several ``(M, 2)`` (the target and the points after it).
    Each target's configuration ``(l*, d*)`` comes from the inverse CC map and the model's inverse
    (the ``l_t0*`` of the paper's switching controller, :func:`target_configuration`); the
    reference moves the configuration from the measured one to each target in turn, on a
    straight line in ``(l, d)`` at the per-cycle limit of the slower axis, maps it through the
    model, and is shifted per segment so that it passes exactly through the targets. Far from
    the target the horizon then asks for what the duty cycles can deliver, not for an unreachable
    point: a least-squares cost with residuals of tens of millimetres converges slowly under
    Gauss-Newton (in the first cycles near the retracted start it took seconds per solve); with
    the ramp the residuals are the model's, and a solve takes a few iterations.

    ``return_states=True`` also returns the ramp's states ``(N + 1, 3)``: within the per-cycle
    limits by construction, they are the cold start of a solve (:meth:`MpcProblem.solve`).
    ``curvature_offset`` [1/m] and ``eta`` are the controller's estimates (curvature disturbance,
    growth per commanded insertion): the configurations and tips are those of the corrected
    model, and the catheter length moves at most ``eta`` times the per-cycle insertion.

    ``arrive_fraction`` (0, 1]: the last cycle into each of the targets but the last moves at most
    this fraction of the per-cycle limit (1: at the limit to the end). A path's point counts as
    passed at the first observation at or beyond it (``control.runner``), so the error it is
    passed with is about the prediction error of the cycle that reaches it, which grows with the
    size of that cycle's move (on the sim rig's square, 35 % of a 0.5 mm step: the growth per
    commanded insertion changes from cycle to cycle); arriving slowly costs at most one cycle per
    point.

    A target whose configuration the tendon range clips (the corrected model cannot bend that
    far at the target's arc length) is not shifted onto: its segment ends at the model's tip of
    the clipped configuration, the nearest the model can reach at that arc length. Shifted, the
    reference asked for a tip the tendon cannot give, and the only axis left, the insertion, was
    driven to whatever the model said bent more: on a twin whose workspace ends before the
    circle's side, the plan retracted the catheter 35 mm (a shorter catheter at the same pull
    bends more in the model) and left the tip 20-40 mm off, where holding the target's arc
    length at full pull leaves it 1-5 mm off. ``report`` (a dict), if given, gets
    ``unreachable``: the indices of such targets.
    """
    if not 0.0 < float(arrive_fraction) <= 1.0:
        raise MpcError(f"ramp_reference: arrive_fraction must be in (0, 1], got {arrive_fraction!r}")
    a = float(arrive_fraction)
    N = horizon
    x0 = np.asarray(x0_m, float).ravel()
    targets = np.atleast_2d(np.asarray(targets_m, float))[:, :2]
    p = prediction.params_vector(model_params)
    configs, offsets = [], []
    start = x0[:2].copy()
    slots = N + 1
    k = 0
    unreachable = []
    for i, target in enumerate(targets):
        clip: dict = {}
        l_star, d_star = target_configuration(prediction, target, pressure_pa=pressure_pa,
                                              model_params=p, bounds=bounds,
                                              fallback_d=float(start[1]),
                                              curvature_offset=curvature_offset, report=clip)
        end = np.array([l_star, d_star])
        end_tip = np.asarray(prediction.tip_disturbed(np.array([l_star, d_star, x0[2]]),
                                                      pressure_pa, p, curvature_offset)).ravel()
        offset = np.zeros(2) if clip["clipped_d"] else target - end_tip
        if clip["clipped_d"]:
            unreachable.append(i)
        delta = end - start
        cycles = max(abs(delta[0]) / (eta * bounds.insert_per_cycle_m),
                     abs(delta[1]) / bounds.tendon_per_cycle_m, 1e-12)
        last = i == len(targets) - 1
        fractions = _arrival_fractions(cycles, 1.0 if last else a)
        j = 0 if i == 0 else 1
        while k < slots:
            frac = fractions[min(j, len(fractions) - 1)]
            configs.append(start + frac * delta)
            offsets.append(offset)
            k += 1
            j += 1
            if frac >= 1.0 and not last:
                break
        start = end
        if k >= slots:
            break
    configs = np.array(configs[:slots])
    full = np.column_stack([configs, np.full(slots, x0[2])])
    tips = np.asarray(prediction.tip_disturbed.map(slots)(
        full.T, pressure_pa, np.tile(p.reshape(-1, 1), (1, slots)), curvature_offset)).T
    reference = tips + np.array(offsets[:slots])
    if report is not None:
        report["unreachable"] = unreachable
    return (reference, full) if return_states else reference
