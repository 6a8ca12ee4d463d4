"""Result objects of identification: fitted values with units, uncertainty, errors, solver statistics.

A :class:`FitResult` is what :func:`mammobot_oc.identification.fit_model` returns. It prints as a
table (:meth:`FitResult.table`) and saves as JSON, YAML or one CSV row; it is never pickled. All
values are SI; CSV column names carry their units (``E_t_Pa``, ``EI_c_N_m2``, ``mae_per_m``).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

__all__ = ["SolverStats", "FitResult", "unit_suffix", "results_frame"]

_UNIT_SUFFIX = {"Pa": "Pa", "N m^2": "N_m2", "m": "m", "1": "1", "m/N": "m_per_N"}


def unit_suffix(unit: str) -> str:
    """A unit written so that it can end a column name (``N m^2`` -> ``N_m2``)."""
    return _UNIT_SUFFIX.get(unit, unit.replace(" ", "_").replace("^", "").replace("/", "_per_"))


@dataclasses.dataclass(frozen=True)
class SolverStats:
    """How the optimum was found."""

    method: str
    converged: bool
    message: str
    iterations: int            # iterations of the best start
    evaluations: int           # residual/Jacobian evaluations over all starts
    starts: int                # local solves run (multi-start)
    time_s: float              # wall time of the whole fit (all starts), without cross-validation
    cost: float                # 1/2 sum of squared residuals at the optimum (residual units^2)
    gradient_norm: float       # max-norm of the gradient in the scaled variables at the optimum

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _clean(value):
    """JSON/YAML-safe plain Python values (NaN and +-inf become None: JSON has neither)."""
    if isinstance(value, (np.floating, float)):
        value = float(value)
        return value if math.isfinite(value) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.ndarray):
        return [_clean(v) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    return value


@dataclasses.dataclass(frozen=True, eq=False)
class FitResult:
    """One model fitted to one dataset.

    Parameter arrays are in the order of ``names`` (SI, units in ``units``). ``stderr`` comes from
    the Gauss-Newton covariance ``sigma^2 (J^T J)^-1``; ``ci95_low/high`` are the Wald intervals
    of ``log p`` (``value * exp(-/+ t(0.975, dof) stderr / value)``), always positive. Errors are in curvature (1/m): ``mae``/``rmse`` on the training data,
    ``cv_mae``/``cv_rmse`` on the held-out folds of k-fold cross-validation (NaN without it).
    """

    model: str
    label: str
    title: str
    from_paper: bool
    kind: str
    dataset: str
    residual: str
    names: tuple[str, ...]
    units: tuple[str, ...]
    values: np.ndarray
    stderr: np.ndarray
    ci95_low: np.ndarray
    ci95_high: np.ndarray
    correlation: np.ndarray
    at_bound: tuple[bool, ...]
    verdict: tuple[str, ...]
    identifiable: bool
    n: int
    dof: int
    sigma: float               # residual standard deviation (residual units)
    mae: float
    rmse: float
    max_abs: float
    cv_mae: float
    cv_rmse: float
    cv_folds: int
    tip_rmse_mm: float         # NaN when the dataset has no tip columns
    solver: SolverStats
    residuals: np.ndarray      # curvature residuals model - data (1/m), training fit
    predictions: np.ndarray    # model curvature at the data (1/m)
    extra_label: str = ""      # e.g. "r_o fitted (labelled extra, not in the paper)"

    # ------------------------------------------------------------------ access
    def value(self, name: str) -> float:
        """Fitted value of parameter ``name`` (SI)."""
        return float(self.values[self._index(name)])

    def std_error(self, name: str) -> float:
        return float(self.stderr[self._index(name)])

    def interval(self, name: str) -> tuple[float, float]:
        i = self._index(name)
        return float(self.ci95_low[i]), float(self.ci95_high[i])

    def _index(self, name: str) -> int:
        if name not in self.names:
            raise KeyError(f"{self.label}: no fitted parameter {name!r} (fitted: "
                           f"{', '.join(self.names) or 'none'})")
        return self.names.index(name)

    @property
    def params(self) -> dict[str, float]:
        """Fitted values by name (SI)."""
        return {n: float(v) for n, v in zip(self.names, self.values)}

    # ------------------------------------------------------------------ output
    def to_dict(self, with_residuals: bool = False) -> dict:
        """A plain mapping (JSON/YAML-safe), values SI with their units."""
        out = {
            "model": self.model, "label": self.label, "title": self.title,
            "from_paper": self.from_paper, "kind": self.kind, "dataset": self.dataset,
            "residual": self.residual, "extra": self.extra_label,
            "parameters": {
                name: {"value": _clean(v), "unit": u, "stderr": _clean(se),
                       "ci95": [_clean(lo), _clean(hi)], "at_bound": bool(b)}
                for name, u, v, se, lo, hi, b in zip(self.names, self.units, self.values,
                                                     self.stderr, self.ci95_low, self.ci95_high,
                                                     self.at_bound)},
            "correlation": _clean(np.asarray(self.correlation)),
            "identifiable": self.identifiable, "verdict": list(self.verdict),
            "errors_per_m": {"mae": _clean(self.mae), "rmse": _clean(self.rmse),
                             "max_abs": _clean(self.max_abs), "cv_mae": _clean(self.cv_mae),
                             "cv_rmse": _clean(self.cv_rmse), "cv_folds": self.cv_folds},
            "tip_rmse_mm": _clean(self.tip_rmse_mm),
            "n": self.n, "dof": self.dof, "sigma": _clean(self.sigma),
            "solver": _clean(self.solver.to_dict()),
        }
        if with_residuals:
            out["residuals_per_m"] = _clean(self.residuals)
        return out

    def to_json(self, path: str | Path | None = None) -> str:
        text = json.dumps(self.to_dict(), indent=2, allow_nan=False)
        if path is not None:
            Path(path).write_text(text + "\n")
        return text

    def to_yaml(self, path: str | Path | None = None) -> str:
        text = yaml.safe_dump(self.to_dict(), sort_keys=False)
        if path is not None:
            Path(path).write_text(text)
        return text

    def row(self) -> dict:
        """One flat row for a table: errors in 1/m, parameters with their units in the names."""
        row = {"model": self.label, "from_paper": self.from_paper, "n": self.n,
               "mae_per_m": self.mae, "rmse_per_m": self.rmse, "max_abs_per_m": self.max_abs,
               "cv_mae_per_m": self.cv_mae, "cv_rmse_per_m": self.cv_rmse,
               "tip_rmse_mm": self.tip_rmse_mm}
        for name, unit, v, se, lo, hi in zip(self.names, self.units, self.values, self.stderr,
                                             self.ci95_low, self.ci95_high):
            suffix = unit_suffix(unit)
            row[f"{name}_{suffix}"] = float(v)
            row[f"{name}_se_{suffix}"] = float(se)
            row[f"{name}_ci95_low_{suffix}"] = float(lo)
            row[f"{name}_ci95_high_{suffix}"] = float(hi)
        row["identifiable"] = self.identifiable
        row["solver_iterations"] = self.solver.iterations
        row["solver_starts"] = self.solver.starts
        row["solver_time_s"] = self.solver.time_s
        return row

    def to_csv(self, path: str | Path) -> None:
        pd.DataFrame([self.row()]).to_csv(path, index=False, lineterminator="\n")

    def table(self) -> str:
        """A plain-text table: parameters with uncertainty, errors, verdict, solver."""
        lines = [f"{self.label}: {self.title}" + ("" if self.from_paper else
                                                   "  [NOT from the paper]"),
                 f"  dataset {self.dataset}, {self.n} points, residual in {self.residual}"]
        if self.extra_label:
            lines.append(f"  {self.extra_label}")
        if self.names:
            lines.append(f"  {'parameter':<10} {'value':>12} {'std. error':>12} "
                         f"{'95 % interval':>27}  unit")
            for name, unit, v, se, lo, hi, b in zip(self.names, self.units, self.values,
                                                    self.stderr, self.ci95_low, self.ci95_high,
                                                    self.at_bound):
                flag = "  (at bound)" if b else ""
                lines.append(f"  {name:<10} {v:12.5g} {se:12.3g} [{lo:12.5g}, {hi:12.5g}]  "
                             f"{unit}{flag}")
            if len(self.names) > 1:
                lines.append("  correlation: " + "; ".join(
                    f"{self.names[i]}-{self.names[j]} {self.correlation[i, j]:+.4f}"
                    for i in range(len(self.names)) for j in range(i + 1, len(self.names))))
        else:
            lines.append("  no free parameters (evaluated as printed)")
        held_out = (f"held-out ({self.cv_folds}-fold) MAE {self.cv_mae:.3f}, RMSE "
                    f"{self.cv_rmse:.3f}" if self.cv_folds else "no cross-validation")
        lines.append(f"  curvature error [1/m]: MAE {self.mae:.3f}, RMSE {self.rmse:.3f}, "
                     f"max {self.max_abs:.3f}; {held_out}")
        if not math.isnan(self.tip_rmse_mm):
            lines.append(f"  tip error: RMSE {self.tip_rmse_mm:.3f} mm")
        for sentence in self.verdict:
            lines.append(f"  identifiability: {sentence}")
        s = self.solver
        lines.append(f"  solver: {s.method}, {'converged' if s.converged else 'NOT converged'} "
                     f"({s.message}), {s.iterations} iterations, {s.evaluations} evaluations, "
                     f"{s.starts} starts, {s.time_s * 1e3:.1f} ms")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.table()


def results_frame(results) -> pd.DataFrame:
    """One row per result (:meth:`FitResult.row`), parameter columns united across models."""
    return pd.DataFrame([r.row() for r in results])
