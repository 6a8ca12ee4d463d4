"""``mammobot-oc reproduce``: the paper's study on the simulated rig, resumable, with its report.

::

    from mammobot_oc.experiments.reproduce import load_reproduce_config, run_reproduce
    result = run_reproduce(load_reproduce_config(section="quick"), out="results/reproduce")
    print(result.table())            # report: results/reproduce/report.md and report.html

Modules: :mod:`.config` (:class:`ReproduceConfig`, the shipped ``controllers/reproduce.yaml``),
:mod:`.steps` (steps, their manifests and when one is complete), :mod:`.pipeline` (the run),
:mod:`.errata` (the print's inconsistencies re-checked), :mod:`.report` (the report from the
run's files), :mod:`.render` (Markdown and self-contained HTML from the same blocks).
"""

from .config import (FIG6_CONTROLLERS, REPRODUCE_FILE, SECTIONS, ReproduceConfig, ReproduceError,
                     load_reproduce_config)
from .pipeline import (RIGS, ReproduceResult, StepOutcome, bench_available, default_workers,
                       plan_steps, run_reproduce)
from .report import build_report, write_report
from .steps import MANIFEST, Step, is_complete

__all__ = ["FIG6_CONTROLLERS", "REPRODUCE_FILE", "SECTIONS", "ReproduceConfig", "ReproduceError",
           "load_reproduce_config", "RIGS", "ReproduceResult", "StepOutcome", "bench_available",
           "default_workers", "plan_steps", "run_reproduce", "build_report", "write_report",
           "MANIFEST", "Step", "is_complete"]
