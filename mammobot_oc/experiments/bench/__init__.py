"""The bench: controllers x protocols x twin samples x seeds, one experiment folder per run.

::

    mammobot-oc bench --samples 20 --workers 2 --out results/bench
    mammobot-oc bench --scheduler local --workers 2 ...     # the same on a Dask LocalCluster

    from mammobot_oc.experiments.bench import load_bench_config, run_bench
    result = run_bench(load_bench_config(samples=4), out="results/bench", workers=2)
    result.table            # pandas.DataFrame, as DIR/bench.csv
    print(result.text())    # medians, spreads, paired differences with intervals

Modules: :mod:`.config` (:class:`BenchConfig`, ``controllers/bench.yaml``, the runs and their
seeds), :mod:`.runner` (execution on a process pool or Dask, resuming, ``bench.csv``),
:mod:`.summary` (statistics of ``summary.json``), :mod:`.figures`.
"""

from .config import (BENCH_FILE, BenchConfig, BenchError, BenchRun, bench_runs,
                     load_bench_config, rig_seed)
from .figures import bench_figures, fig_distributions, fig_paired
from .runner import (TABLE_COLUMNS, TIMING_COLUMNS, BenchResult, bench_identity, run_bench,
                     run_status, unconverged_reasons)
from .summary import PAIRED_METRICS, SUMMARY_METRICS, paired_differences, summarize, summary_text

__all__ = ["BENCH_FILE", "BenchConfig", "BenchError", "BenchRun", "bench_runs",
           "load_bench_config", "rig_seed", "bench_figures", "fig_distributions", "fig_paired",
           "TABLE_COLUMNS", "TIMING_COLUMNS", "BenchResult", "bench_identity", "run_bench",
           "run_status", "unconverged_reasons", "PAIRED_METRICS", "SUMMARY_METRICS", "paired_differences", "summarize",
           "summary_text"]
