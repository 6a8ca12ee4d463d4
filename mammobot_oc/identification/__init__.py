"""Identification: curvature datasets in, fitted model parameters with uncertainty out.

::

    from mammobot_oc.identification import load_curvature_dataset, fit_model
    ds = load_curvature_dataset("datasets/curvature_sweep/curvature_sweep.csv")
    result = fit_model("M2", ds)          # Gauss-Newton / Levenberg-Marquardt on CasADi Functions
    print(result.table())

Layers: :mod:`.datasets` (schema, loading, validation, saving), :mod:`.fitter` (least squares on
CasADi residual Functions, k-fold cross-validation), :mod:`.compiled` and :mod:`.fused` (the same
Functions and the Levenberg-Marquardt loop compiled to C), :mod:`.results` (result objects),
:mod:`.study` and :mod:`.plots` (the Table II study and Fig. 5).
"""

from .datasets import (COLUMNS, SCHEMA, ColumnSpec, CurvatureDataset, DatasetError,
                       curvature_metadata, load_curvature_dataset, save_curvature_dataset,
                       validate_curvature_frame)

__all__ = ["COLUMNS", "SCHEMA", "ColumnSpec", "CurvatureDataset", "DatasetError",
           "curvature_metadata", "load_curvature_dataset", "save_curvature_dataset",
           "validate_curvature_frame"]
from .fitter import (DEFAULT_BOUNDS, START_RANGES, FitOptions, LeastSquaresProblem, fit_model,
                     fold_assignment, least_squares_problem)
from .results import FitResult, SolverStats, results_frame
from .study import (PAPER_TABLE_II_MAE_PER_M, SHIPPED_DATASET, StudyConfig, Table2Study,
                    default_dataset_path, run_table2)

__all__ += ["DEFAULT_BOUNDS", "START_RANGES", "FitOptions", "LeastSquaresProblem", "fit_model",
            "fold_assignment", "least_squares_problem", "FitResult", "SolverStats",
            "results_frame", "PAPER_TABLE_II_MAE_PER_M", "SHIPPED_DATASET", "StudyConfig",
            "Table2Study", "default_dataset_path", "run_table2"]
