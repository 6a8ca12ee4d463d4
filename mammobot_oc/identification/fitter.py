"""Nonlinear least squares over a model's free parameters, on CasADi residual Functions.

For a model with free parameters ``p`` (SI) the decision variables are ``z = log(p / p_ref)``: scaled
to about 1 whatever the unit (E_t is about 1e10 Pa, EI_c about 1e-4 N m^2), positive by
construction, with box bounds ``log(bounds / p_ref)``. One CasADi Function per (model, dataset size,
residual kind), built once with ``model.forward.map(N)`` and cached, returns the weighted residuals
``r``, their Jacobian ``J = dr/dz`` (algorithmic differentiation), the cost ``1/2 r^T r``, the
gradient ``J^T r`` and the Gauss-Newton Hessian ``J^T J``. A projected Levenberg-Marquardt loop
(Marquardt's diagonal scaling, Nielsen's damping update, an active set on the bounds) solves the
2-3 parameter problems in 0.4-2 ms at 1134 rows: with a C compiler the normal-equations Function
and the loop itself are generated as C and compiled once (:mod:`.compiled`, :mod:`.fused`),
without one the same loop runs in Python on interpreted Functions. IPOPT through
``casadi.nlpsol`` is an option. Multi-start screens a seeded set
of log-uniform candidates with one batched cost evaluation and refines the best few.

Residuals are model minus data, in curvature (1/m, as Table II) or, with ``residual="tip"``, in
tip position (m) through the constant-curvature map. Weights select the training rows, so k-fold
cross-validation reuses the same Function.

Uncertainty: ``cov(p) = sigma^2 diag(p) (J^T J)^-1 diag(p)`` with ``sigma^2 = r^T r / (m - n_p)``
(Gauss-Newton, linearised at the optimum); 95 % intervals ``p exp(-/+ t se_p / p)`` are the Wald
intervals of ``z = log p`` with Student's t (always positive).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
import weakref

import casadi as ca
import numpy as np
from scipy import stats

from ..models import Model, get_model
from ..models.geometry import cc_tip, cc_tip_function
from ..params import RobotParams
from .compiled import compile_function
from .datasets import CurvatureDataset, DatasetError
from .results import FitResult, SolverStats

__all__ = ["FitOptions", "DEFAULT_BOUNDS", "START_RANGES", "LeastSquaresProblem", "fit_model",
           "fold_assignment", "least_squares_problem", "reject_unknown_keys"]

#: Hard bounds (SI) of the parameters the paper identifies, inside RobotParams' own bounds (500 GPa
#: is above any tendon or tube material: NiTi 40-75 GPa, steel 200 GPa); others p_ref * [1e-3, 1e3].
DEFAULT_BOUNDS: dict[str, tuple[float, float]] = {
    "E_t": (1e3, 5e11), "E_c": (1e3, 5e11), "EI_c": (1e-10, 0.5), "r_o": (1e-7, 1e-2)}

#: Ranges (SI) the multi-start draws its log-uniform candidates from: physically plausible values
#: (NiTi E 40-75 GPa, notched-tube EI 3e-5 to 6e-4 N m^2, PHYSICS.md) widened by decades, and Table I.
START_RANGES: dict[str, tuple[float, float]] = {
    "E_t": (1e5, 3e11), "E_c": (1e5, 3e11), "EI_c": (1e-7, 1e-2), "r_o": (1e-5, 5e-3)}

_METHODS = ("lm", "ipopt")
#: a cost change below this fraction of the cost is rounding (double precision)
_RELATIVE_EPS = 1e-16
_NOT_FINITE_MESSAGE = "cost not finite at the start"
_RESIDUALS = ("curvature", "tip")


@dataclasses.dataclass(frozen=True)
class FitOptions:
    """Settings of a fit (frozen; unknown keys in :meth:`from_dict` are errors).

    Parameters
    ----------
    residual : {"curvature", "tip"}
        Residuals in curvature (1/m, as Table II) or in tip position (m; needs tip columns).
    method : {"lm", "ipopt"}
        Projected Levenberg-Marquardt on the Gauss-Newton Hessian (default) or IPOPT.
    multistart : int
        Local solves from the best screened candidates, besides the reference start (0: only it).
    candidates : int
        Log-uniform candidates screened by one batched cost evaluation.
    max_iter, xtol, gtol
        Iteration limit; step tolerance on ``z`` (relative to ``1 + |z|``); projected-gradient
        tolerance relative to the initial cost.
    cv_folds : int
        k of k-fold cross-validation, at least 2 (0: none; the held-out errors are then NaN).
    confidence : float
        Level of the intervals.
    seed : int
        Seed of the multi-start candidates and of the fold assignment.
    compile : bool
        Compile the hot Function to C with the system compiler (cached on disk); falls back to
        the interpreted Function without a compiler. Same numbers either way.
    bounds : dict
        Per-parameter (low, high) in SI, over :data:`DEFAULT_BOUNDS`.
    start : dict
        Per-parameter reference start in SI (default: the model's fixed values).
    """

    residual: str = "curvature"
    method: str = "lm"
    multistart: int = 4
    candidates: int = 48
    max_iter: int = 200
    xtol: float = 1e-13
    gtol: float = 1e-15
    cv_folds: int = 5
    confidence: float = 0.95
    seed: int = 0
    compile: bool = True
    bounds: dict = dataclasses.field(default_factory=dict)
    start: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        if self.residual not in _RESIDUALS:
            raise ValueError(f"FitOptions.residual must be one of {_RESIDUALS}, got {self.residual!r}")
        if self.method not in _METHODS:
            raise ValueError(f"FitOptions.method must be one of {_METHODS}, got {self.method!r}")
        for name in ("multistart", "candidates", "max_iter", "cv_folds", "seed"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"FitOptions.{name} must be a non-negative integer, got {value!r}")
        if self.max_iter < 1:
            raise ValueError(f"FitOptions.max_iter must be at least 1, got {self.max_iter!r}")
        if self.cv_folds == 1:
            # one fold holds out every row and trains on none
            raise ValueError("FitOptions.cv_folds must be 0 (no cross-validation) or at least 2, "
                             "got 1")
        for name in ("confidence", "xtol", "gtol"):
            value = getattr(self, name)
            if not _is_number(value) or value < 0.0:
                raise ValueError(f"FitOptions.{name} must be a non-negative number, got {value!r}")
        if not 0.0 < self.confidence < 1.0:
            raise ValueError(f"FitOptions.confidence must lie in (0, 1), got {self.confidence!r}")
        for what in ("bounds", "start"):
            if not isinstance(getattr(self, what), dict):
                raise ValueError(f"FitOptions.{what} must map parameter names to values (SI), got "
                                 f"{getattr(self, what)!r}")
        for name, pair in self.bounds.items():
            if (not isinstance(pair, (tuple, list)) or len(pair) != 2
                    or not all(_is_number(v) for v in pair)
                    or not 0.0 < float(pair[0]) < float(pair[1])):
                raise ValueError(f"FitOptions.bounds[{name!r}] must be (low, high) with "
                                 f"0 < low < high (SI), got {pair!r}")
        for name, value in self.start.items():
            if not _is_number(value) or not float(value) > 0.0:
                raise ValueError(f"FitOptions.start[{name!r}] must be positive (SI), got {value!r}")

    @classmethod
    def from_dict(cls, data: dict, source: str = "<options>") -> "FitOptions":
        data = dict(reject_unknown_keys(cls, data, source, "fit option"))
        # YAML 1.1 reads 1e8 (no dot) as text: numbers written that way are converted here
        for name in ("confidence", "xtol", "gtol"):
            if name in data:
                data[name] = _yaml_float(data[name])
        if isinstance(data.get("bounds"), dict):
            data["bounds"] = {k: tuple(_yaml_float(x) for x in v) if isinstance(v, list) else v
                              for k, v in data["bounds"].items()}
        if isinstance(data.get("start"), dict):
            data["start"] = {k: _yaml_float(v) for k, v in data["start"].items()}
        try:
            return cls(**data)
        except ValueError as exc:
            raise ValueError(f"{source}: {exc}") from None


def _yaml_float(value):
    """``value`` as a float if it is text that reads as a number (``"1e8"``), else unchanged."""
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


def _is_number(value) -> bool:
    """A real, finite number (not a bool, not text)."""
    return (not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating))
            and math.isfinite(float(value)))


def reject_unknown_keys(cls, data, source: str, what: str = "key") -> dict:
    """``data`` if it is a mapping whose keys are all fields of dataclass ``cls``, else an error."""
    if not isinstance(data, dict):
        raise ValueError(f"{source}: expected a mapping of {cls.__name__} settings, got "
                         f"{type(data).__name__}")
    fields = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - fields)
    if unknown:
        raise ValueError(f"{source}: unknown {what} {unknown[0]!r}; known: "
                         f"{', '.join(sorted(fields))}")
    return data


# ============================================================================ residual Functions
_PROBLEMS: "weakref.WeakKeyDictionary[Model, dict]" = weakref.WeakKeyDictionary()


class LeastSquaresProblem:
    """The cached CasADi Functions of one (model, dataset size, residual kind).

    ``evaluate(z, p_ref, data, w) -> (r, J, cost, g, H, kappa)``, ``normal -> (cost, g, H)``,
    ``cost`` and ``residual_only -> r``;
    ``data`` rows are :attr:`rows` (SI), ``w`` the per-row weights (1 train, 0 held out).
    With ``compile`` (and a C compiler) ``normal`` is compiled C (:mod:`.compiled`), the others
    interpreted scalar graphs; :attr:`compiled` says which.
    """

    def __init__(self, model: Model, n: int, residual: str = "curvature", compile: bool = True):
        if residual not in _RESIDUALS:
            raise ValueError(f"residual must be one of {_RESIDUALS}, got {residual!r}")
        self.model, self.n, self.residual = model, n, residual
        inputs = list(model.forward.name_in()[:-1])       # l, l_t0, P[, delta_s]
        targets = ["kappa"] if residual == "curvature" else ["tip_x", "tip_y"]
        self.inputs, self.rows = tuple(inputs), tuple(inputs + targets)
        n_p = len(model.free)
        z = ca.MX.sym("z", n_p)
        p_ref = ca.MX.sym("p_ref", n_p)
        data = ca.MX.sym("data", len(self.rows), n)
        w = ca.MX.sym("w", 1, n)
        p = p_ref * ca.exp(z)
        columns = [data[i, :] for i in range(len(inputs))]
        kappa = model.forward_map(n)(*columns, ca.repmat(p, 1, n))
        if residual == "curvature":
            r = (w * (kappa - data[len(inputs), :])).T
        else:
            x, y, _ = cc_tip_function(ca.MX).map(n)(data[0, :], kappa)
            r = ca.vertcat((w * (x - data[len(inputs), :])).T,
                           (w * (y - data[len(inputs) + 1, :])).T)
        J = ca.jacobian(r, z)
        cost = 0.5 * ca.dot(r, r)
        names_in = ["z", "p_ref", "data", "w"]
        self.evaluate = ca.Function(f"{model.name}_lsq", [z, p_ref, data, w],
                                    [r, J, cost, J.T @ r, J.T @ J, kappa], names_in,
                                    ["r", "J", "cost", "g", "H", "kappa"])
        self.cost = ca.Function(f"{model.name}_lsq_cost_{residual}_{n}", [z, p_ref, data, w],
                                [cost], names_in, ["cost"])
        self.cost_mx = self.cost
        self.residual_only = ca.Function(f"{model.name}_lsq_residual", [z, p_ref, data, w], [r],
                                         names_in, ["r"])
        # the terms one Levenberg-Marquardt iteration needs, and nothing else: one row's
        # contribution (its residual and Jacobian computed once), summed by a reducing map
        point = self._normal_point(model, len(inputs), residual)
        summed = point.map(n, [True, True, False, False], [True, True, True])
        self.normal_mx = ca.Function(f"{model.name}_lsq_normal_{residual}_{n}",
                                     [z, p_ref, data, w], summed(z, p_ref, data, w), names_in,
                                     ["cost", "g", "H"])
        self.residual_mx = self.residual_only
        # expanded to scalar graphs: about twice as fast to evaluate as the MX graphs of map
        self.evaluate, self.cost, self.normal, self.residual_only = (
            f.expand() for f in (self.evaluate, self.cost, self.normal_mx, self.residual_only))
        # compiled to C (cached on disk), the hot Function is about 4x faster again
        self.compiled = False
        if compile:
            fast = compile_function(self.normal_mx)
            if fast is not None:
                self.normal, self.compiled = fast, True
        self._z, self._p_ref, self._data, self._w, self._cost_expr = z, p_ref, data, w, cost
        self._cost_batches: dict[int, ca.Function] = {}
        self._ipopt = None
        self._fused: ca.Function | None | bool = False      # False: not built yet

    def fused(self) -> ca.Function | None:
        """The compiled chunk of Levenberg-Marquardt iterations (:mod:`.fused`), or ``None``."""
        if self._fused is False:
            self._fused = None
            if self.compiled and len(self.model.free):
                from .fused import fused_chunk
                self._fused = fused_chunk(self, _RELATIVE_EPS)
        return self._fused

    @staticmethod
    def _normal_point(model: Model, n_inputs: int, residual: str) -> ca.Function:
        """``(z, p_ref, row, w) -> (1/2 r^T r, J^T r, J^T J)`` of one data row (scalar graph)."""
        n_p = len(model.free)
        z, p_ref = ca.SX.sym("z", n_p), ca.SX.sym("p_ref", n_p)
        row = ca.SX.sym("row", n_inputs + (1 if residual == "curvature" else 2))
        w = ca.SX.sym("w")
        kappa = model.forward(*[row[i] for i in range(n_inputs)], p_ref * ca.exp(z))
        if residual == "curvature":
            r = w * (kappa - row[n_inputs])
        else:
            x, y, _ = cc_tip(row[0], kappa)
            r = w * ca.vertcat(x - row[n_inputs], y - row[n_inputs + 1])
        J = ca.jacobian(r, z)
        return ca.Function(f"{model.name}_lsq_row", [z, p_ref, row, w],
                           [0.5 * ca.dot(r, r), J.T @ r, J.T @ J])

    def cost_batch(self, k: int) -> ca.Function:
        """``cost`` mapped over ``k`` candidate columns of ``z`` (data and weights shared)."""
        if k not in self._cost_batches:
            batch = self.cost_mx.map(k, [False, True, True, True], [False])
            fast = compile_function(ca.Function(f"{self.cost_mx.name()}_batch{k}",
                                                batch.mx_in(), [batch(*batch.mx_in())],
                                                batch.name_in(), batch.name_out())) \
                if self.compiled else None
            self._cost_batches[k] = fast if fast is not None else \
                self.cost.map(k, [False, True, True, True], [False])
        return self._cost_batches[k]

    def ipopt(self) -> ca.Function:
        """IPOPT on the same cost (built once)."""
        if self._ipopt is None:
            par = ca.vertcat(self._p_ref, ca.vec(self._data), ca.vec(self._w))
            nlp = {"x": self._z, "p": par, "f": self._cost_expr}
            self._ipopt = ca.nlpsol(f"{self.model.name}_ipopt", "ipopt", nlp,
                                    {"print_time": False, "ipopt.print_level": 0,
                                     "ipopt.sb": "yes", "ipopt.tol": 1e-14,
                                     "ipopt.max_iter": 500})
        return self._ipopt


def least_squares_problem(model: Model, n: int, residual: str = "curvature",
                          compile: bool = True) -> LeastSquaresProblem:
    """The :class:`LeastSquaresProblem` of ``model`` for ``n`` data rows, built once and cached."""
    cache = _PROBLEMS.setdefault(model, {})
    key = (n, residual, compile)
    if key not in cache:
        cache[key] = LeastSquaresProblem(model, n, residual, compile)
    return cache[key]


def _data_matrix(problem: LeastSquaresProblem, dataset: CurvatureDataset) -> np.ndarray:
    columns = {"l": dataset.l, "l_t0": dataset.l_t0, "P": dataset.P}
    if "delta_s" in problem.rows:
        if not dataset.has_delta_s:
            raise DatasetError(f"{dataset.source}: model {problem.model.name} needs the column "
                               f"'delta_s_mm' (sheath-catheter misalignment)")
        columns["delta_s"] = dataset.delta_s
    if problem.residual == "curvature":
        columns["kappa"] = dataset.kappa
    else:
        if not dataset.has_tip:
            raise DatasetError(f"{dataset.source}: residual='tip' needs the columns 'tip_x_mm' and "
                               f"'tip_y_mm'")
        columns["tip_x"], columns["tip_y"] = dataset.tip
    return np.vstack([columns[name] for name in problem.rows])


# ============================================================================ local solvers
@dataclasses.dataclass
class _Local:
    z: np.ndarray
    cost: float
    iterations: int
    evaluations: int
    converged: bool
    message: str
    gradient_norm: float


def _evaluate(problem, z, p_ref, data, w):
    out = problem.evaluate(z, p_ref, data, w)
    r = np.asarray(out[0]).ravel()
    J = np.asarray(out[1]).reshape(r.size, z.size)
    return r, J, float(out[2]), np.asarray(out[3]).ravel(), np.asarray(out[4]).reshape(z.size, z.size)


def _normal(problem, z, p_ref, data, w):
    cost, g, H = problem.normal(z, p_ref, data, w)
    return float(cost), np.asarray(g).ravel(), np.asarray(H).reshape(z.size, z.size)


def _projected_gradient(z, g, lo, hi):
    return z - np.clip(z - g, lo, hi)


def _levenberg_marquardt(problem, z0, p_ref, data, w, lo, hi, options: FitOptions) -> _Local:
    """Projected Levenberg-Marquardt in the scaled variables (Nielsen's damping update).

    Runs as compiled chunks of iterations (:mod:`.fused`) when the problem has them, else as
    this Python loop; both take the same decisions.
    """
    z = np.clip(np.asarray(z0, float), lo, hi)
    chunk = problem.fused()
    if chunk is not None:
        return _levenberg_marquardt_fused(chunk, z, p_ref, data, w, lo, hi, options)
    cost, g, H = _normal(problem, z, p_ref, data, w)
    evaluations = 1
    if z.size == 0:
        return _Local(z, cost, 0, evaluations, True, "no free parameters", 0.0)
    if not math.isfinite(cost):
        return _Local(z, cost, 0, evaluations, False, _NOT_FINITE_MESSAGE, math.inf)
    gtol = options.gtol * max(cost, 1e-300)
    mu = 1e-3 * max(float(np.max(np.diag(H))), 1e-300)
    nu = 2.0
    message, converged = "iteration limit", False
    for iteration in range(1, options.max_iter + 1):
        # active set: a variable on its bound whose gradient points outward stays there, so the
        # step of the others is not computed as if it could move
        free = ~(((z <= lo) & (g > 0.0)) | ((z >= hi) & (g < 0.0)))
        step = np.zeros_like(z)
        if free.any():
            Hf = H[np.ix_(free, free)]
            diag = np.maximum(np.diag(Hf), 1e-12 * max(float(np.max(np.diag(H))), 1e-300))
            try:
                step[free] = np.linalg.solve(Hf + mu * np.diag(diag), -g[free])
            except np.linalg.LinAlgError:
                step[free] = np.linalg.lstsq(Hf + mu * np.diag(diag), -g[free], rcond=None)[0]
        z_new = np.clip(z + step, lo, hi)
        s = z_new - z
        predicted = -(g @ s + 0.5 * s @ H @ s)
        if 0.0 <= predicted <= _RELATIVE_EPS * cost:
            # the model promises less than rounding can show: the optimum, to machine precision
            message, converged = "predicted decrease below machine precision", True
            break
        cost_new, g_new, H_new = _normal(problem, z_new, p_ref, data, w)
        evaluations += 1
        if math.isfinite(cost_new) and cost_new <= cost and predicted > 0.0:
            rho = (cost - cost_new) / predicted
            z, cost, g, H = z_new, cost_new, g_new, H_new
            mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            nu = 2.0
            if np.max(np.abs(s)) <= options.xtol * (1.0 + np.max(np.abs(z))):
                message, converged = "step below xtol", True
                break
            if cost == 0.0:
                message, converged = "zero residual", True
                break
        else:
            mu *= nu
            nu *= 2.0
            if np.max(np.abs(s)) <= options.xtol * (1.0 + np.max(np.abs(z))) or mu > 1e30:
                # no step that decreases the cost exists at machine precision
                message, converged = "no further decrease (at optimum to machine precision)", True
                break
        if np.max(np.abs(_projected_gradient(z, g, lo, hi))) <= gtol:
            message, converged = "projected gradient below gtol", True
            break
    pg = float(np.max(np.abs(_projected_gradient(z, g, lo, hi))))
    return _Local(z, cost, iteration, evaluations, converged, message, pg)


def _levenberg_marquardt_fused(chunk, z, p_ref, data, w, lo, hi, options):
    from .fused import CHUNK, NOT_FINITE, STOP_MESSAGES, initial_state, unpack
    state = initial_state(z)
    tol = np.array([options.xtol, options.gtol, options.max_iter])
    # the first chunk spends one of its calls on the start, so one more chunk may be needed
    for _ in range(0, options.max_iter + CHUNK, CHUNK):
        state = np.asarray(chunk(state, p_ref, data, w, lo, hi, tol)).ravel()
        out = unpack(state, z.size)
        if out["done"] or out["iterations"] >= options.max_iter:
            break
    code = int(out["code"])
    if code == NOT_FINITE:
        return _Local(out["z"], out["cost"], 0, 1, False, _NOT_FINITE_MESSAGE, math.inf)
    pg = float(np.max(np.abs(_projected_gradient(out["z"], out["g"], lo, hi))))
    return _Local(out["z"], out["cost"], int(out["iterations"]), int(out["evaluations"]),
                  code > 0, STOP_MESSAGES.get(code, "iteration limit"), pg)


def _ipopt(problem, z0, p_ref, data, w, lo, hi, options: FitOptions) -> _Local:
    solver = problem.ipopt()
    par = np.concatenate([np.asarray(p_ref).ravel(), np.asarray(data).ravel(order="F"),
                          np.asarray(w).ravel()])
    sol = solver(x0=np.clip(z0, lo, hi), p=par, lbx=lo, ubx=hi)
    stats_ = solver.stats()
    z = np.asarray(sol["x"]).ravel()
    _, _, cost, g, _ = _evaluate(problem, z, p_ref, data, w)
    return _Local(z, cost, int(stats_.get("iter_count", 0)), int(stats_.get("iter_count", 0)) + 1,
                  bool(stats_.get("success", False)), str(stats_.get("return_status", "")),
                  float(np.max(np.abs(_projected_gradient(z, g, lo, hi)))) if z.size else 0.0)


def _local(problem, z0, p_ref, data, w, lo, hi, options):
    solve = _levenberg_marquardt if options.method == "lm" else _ipopt
    return solve(problem, z0, p_ref, data, w, lo, hi, options)


# ============================================================================ the fit
def _bounds_and_reference(model: Model, options: FitOptions):
    unknown = sorted((set(options.bounds) | set(options.start)) - set(model.free))
    if unknown:
        raise ValueError(f"{model.name}: bounds/start given for {unknown[0]!r}, which is not a free "
                         f"parameter (free: {', '.join(model.free) or 'none'})")
    p_ref = model.params_vector().copy()
    for i, name in enumerate(model.free):
        if name in options.start:
            p_ref[i] = float(options.start[name])
    lo, hi, start_lo, start_hi = [], [], [], []
    for i, name in enumerate(model.free):
        b = options.bounds.get(name, DEFAULT_BOUNDS.get(name, (p_ref[i] * 1e-3, p_ref[i] * 1e3)))
        s = START_RANGES.get(name, (p_ref[i] / 10.0, p_ref[i] * 10.0))
        s = (max(s[0], b[0]), min(s[1], b[1]))
        if not s[0] < s[1]:
            # the plausible range lies outside the given bounds: draw the candidates inside them
            # (an inverted range would put every candidate outside the bounds)
            s = b
        lo.append(b[0]), hi.append(b[1])
        start_lo.append(s[0]), start_hi.append(s[1])
        p_ref[i] = min(max(p_ref[i], b[0]), b[1])
    to_z = lambda v: np.log(np.asarray(v, float) / p_ref)  # noqa: E731
    return p_ref, to_z(lo), to_z(hi), to_z(start_lo), to_z(start_hi)


def _multistart(problem, p_ref, data, w, lo, hi, slo, shi, options, z_first=None):
    """Best local solution over the reference start and the best screened candidates."""
    n_p = p_ref.size
    starts = [np.zeros(n_p) if z_first is None else z_first]
    if n_p and options.multistart and options.candidates:
        rng = np.random.default_rng(options.seed)
        cand = slo[:, None] + (shi - slo)[:, None] * rng.random((n_p, options.candidates))
        costs = np.asarray(problem.cost_batch(options.candidates)(cand, p_ref, data, w)).ravel()
        costs = np.where(np.isfinite(costs), costs, np.inf)
        for j in np.argsort(costs)[:options.multistart]:
            if np.isfinite(costs[j]):
                starts.append(cand[:, j])
    best, evaluations = None, 0
    for z0 in starts:
        local = _local(problem, z0, p_ref, data, w, lo, hi, options)
        evaluations += local.evaluations
        if math.isfinite(local.cost) and (best is None or local.cost < best.cost):
            best = local
    if best is None:
        raise ValueError(f"{problem.model.name}: the cost is not finite at any start; check the "
                         f"dataset's robot geometry and the bounds")
    return best, evaluations + (1 if len(starts) > 1 else 0), len(starts)


def _verdict(names, values, stderr, corr, at_bound, rank_ok):
    """Plain-words identifiability: which parameters the data cannot determine or separate."""
    if not names:
        return ("no free parameters: nothing to identify",), True
    rel = np.array([stderr[i] / abs(values[i]) if values[i] else math.inf
                    for i in range(len(names))])
    problems, notes = [], []
    for i, name in enumerate(names):
        if at_bound[i]:
            problems.append(f"{name} stopped at its bound ({values[i]:.4g}); the data push it "
                            f"outside the allowed range, so its interval is not meaningful")
    if not rank_ok:
        problems.append("the Jacobian is rank-deficient: " + ", ".join(names) +
                        " are not all determined by these data")
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            c = corr[i, j]
            if not (math.isfinite(c) and abs(c) > 0.99):
                continue
            if max(rel[i], rel[j]) > 0.1:
                problems.append(f"{names[i]} and {names[j]} cannot be separated by these data "
                                f"(correlation {c:+.4f}, standard errors {rel[i]:.0%} and "
                                f"{rel[j]:.0%}): the data fix a combination of them, not each one")
            else:
                notes.append(f"{names[i]} and {names[j]} are strongly correlated ({c:+.4f}): the "
                             f"data mainly fix a combination of them; each is still determined "
                             f"(standard errors {rel[i]:.2%}, {rel[j]:.2%}), but noisier data "
                             f"would blur them together")
    for i, name in enumerate(names):
        if not math.isfinite(rel[i]) or rel[i] > 0.5:
            problems.append(f"{name} is poorly determined (standard error "
                            f"{'infinite' if not math.isfinite(rel[i]) else f'{rel[i]:.0%}'} of "
                            f"its value)")
    if problems:
        return tuple(problems + notes), False
    off = [abs(corr[i, j]) for i in range(len(names)) for j in range(i + 1, len(names))]
    summary = (f"all parameters are determined: largest |correlation| "
               f"{max(off) if off else 0.0:.4f}, largest relative standard error {rel.max():.2%}")
    return (summary, *notes), True


def _determined_combination(names, values, J, cov_z) -> str:
    """The product of powers of the parameters that the data do determine, in words.

    The best-determined direction of ``z = log p`` is the eigenvector of ``J^T J`` with the
    largest eigenvalue; scaled so that its largest exponent is 1 it gives ``c``, and
    ``prod p_i^(c_i)`` is known to the relative standard error ``sqrt(c^T cov(z) c)``.
    """
    _, vecs = np.linalg.eigh(J.T @ J)
    c = vecs[:, -1] / vecs[np.argmax(np.abs(vecs[:, -1])), -1]
    value = float(np.prod(values ** c))
    rel = math.sqrt(max(float(c @ cov_z @ c), 0.0))
    terms = " ".join(f"{name}^{e:+.2f}" for name, e in zip(names, c) if abs(e) > 0.005)
    return (f"what the data do determine is the combination {terms} = {value:.4g} (SI), to "
            f"{rel:.2%}")


@functools.lru_cache(maxsize=64)
def _registered_model(name: str, robot: RobotParams, free: tuple[str, ...] | None) -> Model:
    # models are pure and RobotParams is frozen: one build (and one set of residual Functions
    # per dataset size) serves every fit of the same model on the same geometry
    return get_model(name, robot, free=free)


def _resolve_model(model, dataset: CurvatureDataset, free) -> Model:
    if isinstance(model, Model):
        if free is not None and tuple(free) != model.free:
            return model.with_params(free=tuple(free))
        return model
    return _registered_model(str(model), dataset.robot, None if free is None else tuple(free))


def fit_model(model: Model | str, dataset: CurvatureDataset, options: FitOptions | None = None, *,
              free=None, label: str | None = None, extra_label: str = "",
              progress=None) -> FitResult:
    """Fit ``model`` (a :class:`Model` or a registered name) to ``dataset``; return a :class:`FitResult`.

    A name is built on the dataset's geometry (``dataset.robot``). ``free`` overrides the free
    parameters (for example ``("r_o",)`` for K2); ``label`` names the result (default: the model's
    name). Models without free parameters are evaluated as they are. ``progress`` is an optional
    callable taking a short message.
    """
    options = FitOptions() if options is None else options
    model = _resolve_model(model, dataset, free)
    label = label or model.name
    n = len(dataset)
    problem = least_squares_problem(model, n, options.residual, options.compile)
    # converted to casadi.DM once: numpy -> DM conversion of the data on every call costs more
    # than evaluating the residuals (measured: 0.54 ms vs 0.29 ms per call at 1134 rows)
    data = ca.DM(_data_matrix(problem, dataset))
    weights = ca.DM.ones(1, n)
    p_ref, lo, hi, slo, shi = _bounds_and_reference(model, options)
    n_p = p_ref.size

    if options.method == "lm":
        problem.fused()          # build (or load) the compiled Functions outside the timed solve
    if n_p and options.multistart and options.candidates:
        problem.cost_batch(options.candidates)
    t0 = time.perf_counter()
    best, evaluations, starts = _multistart(problem, p_ref, data, weights, lo, hi, slo, shi, options)
    elapsed = time.perf_counter() - t0

    r, J, cost, g, _ = _evaluate(problem, best.z, p_ref, data, weights)
    kappa = np.asarray(problem.evaluate(best.z, p_ref, data, weights)[5]).ravel()
    values = p_ref * np.exp(best.z)
    m = r.size
    dof = m - n_p
    sigma = math.sqrt(2.0 * cost / dof) if dof > 0 else math.nan
    stderr = np.full(n_p, math.inf)
    corr = np.eye(n_p)
    rank_ok = True
    if n_p:
        JtJ = J.T @ J
        eig = np.linalg.eigvalsh(JtJ)
        rank_ok = bool(eig.min() > 1e-12 * max(eig.max(), 1e-300))
        cov_z = sigma ** 2 * np.linalg.pinv(JtJ, rcond=1e-14)
        cov_p = cov_z * np.outer(values, values)
        if rank_ok:
            stderr = np.sqrt(np.maximum(np.diag(cov_p), 0.0))
            with np.errstate(invalid="ignore", divide="ignore"):
                corr = cov_p / np.outer(stderr, stderr)
        else:
            corr = np.full((n_p, n_p), math.nan)
            np.fill_diagonal(corr, 1.0)
    t_q = stats.t.ppf(0.5 + options.confidence / 2.0, dof) if dof > 0 else math.inf
    # intervals in the fitted variable z = log(p / p_ref): positive, and the linearisation is
    # better there than in p for parameters known to a factor (se_z = se_p / p)
    with np.errstate(over="ignore", invalid="ignore"):
        ci_low = values * np.exp(-t_q * stderr / values)
        ci_high = values * np.exp(t_q * stderr / values)
    at_bound = tuple(bool(abs(best.z[i] - lo[i]) < 1e-9 or abs(best.z[i] - hi[i]) < 1e-9)
                     for i in range(n_p))
    verdict, identifiable = _verdict(model.free, values, stderr, corr, at_bound, rank_ok)
    if not identifiable and n_p > 1 and math.isfinite(sigma):
        verdict = verdict + (_determined_combination(model.free, values, J, cov_z),)

    curv_res = kappa - dataset.kappa
    tip_rmse_mm = math.nan
    if dataset.has_tip:
        x, y, _ = cc_tip_function().map(n)(dataset.l.reshape(1, -1), kappa.reshape(1, -1))
        tx, ty = dataset.tip
        tip_rmse_mm = float(np.sqrt(np.mean((np.asarray(x).ravel() - tx) ** 2 +
                                            (np.asarray(y).ravel() - ty) ** 2)) * 1e3)
    cv_res, folds = _cross_validate(problem, p_ref, data, best.z, lo, hi, options, dataset)
    if progress is not None:
        progress(f"{label}: MAE {np.mean(np.abs(curv_res)):.3f} 1/m, "
                 f"{elapsed * 1e3:.1f} ms, {starts} starts")
    solver = SolverStats(method=options.method, converged=best.converged, message=best.message,
                         iterations=best.iterations, evaluations=evaluations, starts=starts,
                         time_s=elapsed, cost=float(cost), gradient_norm=best.gradient_norm)
    return FitResult(
        model=model.name, label=label, title=model.title, from_paper=model.from_paper,
        kind=model.kind, dataset=dataset.name, residual=options.residual, names=model.free,
        units=model.free_units, values=values, stderr=stderr, ci95_low=ci_low, ci95_high=ci_high,
        correlation=corr, at_bound=at_bound, verdict=verdict,
        identifiable=identifiable, n=n, dof=dof, sigma=sigma,
        mae=float(np.mean(np.abs(curv_res))), rmse=float(np.sqrt(np.mean(curv_res ** 2))),
        max_abs=float(np.max(np.abs(curv_res))),
        cv_mae=float(np.mean(np.abs(cv_res))), cv_rmse=float(np.sqrt(np.mean(cv_res ** 2))),
        cv_folds=folds, tip_rmse_mm=tip_rmse_mm, solver=solver, residuals=curv_res,
        predictions=kappa, extra_label=extra_label)


def fold_assignment(n: int, k: int, seed: int) -> np.ndarray:
    """Fold index of each of ``n`` rows for k-fold cross-validation (seeded shuffle)."""
    folds = np.arange(n) % k
    return np.random.default_rng(seed).permutation(folds)


def _cross_validate(problem, p_ref, data, z_full, lo, hi, options, dataset):
    """Held-out curvature residuals of k-fold cross-validation (refit on each training split)."""
    n = data.shape[1]
    k = min(options.cv_folds, n // 2)
    kappa_meas = dataset.kappa
    if k < 2:
        # no cross-validation: there is no held-out error (the training error is not one)
        return np.full(n, math.nan), 0
    fold = fold_assignment(n, k, options.seed)
    held_out = np.empty(n)
    for i in range(k):
        w = ca.DM((fold != i).astype(float).reshape(1, -1))
        # warm start from the full fit: the training optimum is unique and close to it
        local = _local(problem, z_full, p_ref, data, w, lo, hi, options)
        kappa = np.asarray(problem.evaluate(local.z, p_ref, data, w)[5]).ravel()
        test = fold == i
        held_out[test] = kappa[test] - kappa_meas[test]
    return held_out, k
