"""Run a bench: every run one experiment folder, on a process pool or a Dask cluster.

::

    from mammobot_oc.experiments.bench import load_bench_config, run_bench
    result = run_bench(load_bench_config(samples=4, protocols=["target"], max_targets=2),
                       out="results/bench", workers=2)
    print(result.table())

``DIR/runs/<run_id>/`` holds each run's experiment folder (``metrics.json``, ``cycles.csv``, ...)
and ``run.json`` (the bench's record of the run, written last and atomically). A run is
*finished* when its ``run.json`` names the same experiment settings and its ``metrics.json`` is
complete; a restart skips finished runs and redoes the others from scratch (a run cut off by an
interrupt or a dead worker leaves a folder without ``run.json``).

Reproducible: a run's result depends on its settings only (the twin sample, the rig seed derived
from (seed, sample), the controller), never on which worker ran it or when it finished; the
table is assembled in the order of :func:`bench_runs`, so the same bench gives the same
``bench.csv`` on the pool and on Dask. The columns in :data:`TIMING_COLUMNS` (wall time) are the
exception; ``summary.json`` keeps the SHA-256 of the table without them (``identity``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import os
import shutil
import socket
import sys
import time
from pathlib import Path

import pandas as pd
import yaml

from ...params import load_yaml_mapping
from ..metrics import METRIC_KEYS
from .config import BenchConfig, BenchError, BenchRun, bench_runs

__all__ = ["BenchResult", "run_bench", "bench_identity", "TABLE_COLUMNS", "TIMING_COLUMNS",
           "run_status", "unconverged_reasons"]

#: Columns that measure the machine, not the controller: left out of the identity check.
TIMING_COLUMNS = ("wall_s",)

#: The columns of ``bench.csv``, in order.
TABLE_COLUMNS = (("run_id", "controller", "protocol", "sample", "seed", "rig_seed", "status",
                  "n_targets", "n_converged", "converged_frac", "cycles", "completion_s")
                 + tuple(f"{frame}_{key}" for frame in ("vision", "truth") for key in METRIC_KEYS)
                 + ("fallbacks", "late_fallbacks", "unconverged") + TIMING_COLUMNS)

#: A wall-clock deadline a solve never reaches on a simulated rig (the bound of the MPC setting).
_NO_DEADLINE = "1000 s"


@dataclasses.dataclass(frozen=True, eq=False)
class BenchResult:
    """What :func:`run_bench` made.

    ``table``: one row per run (``bench.csv``, columns :data:`TABLE_COLUMNS`); ``summary``: the
    contents of ``summary.json``; ``paths``: the files written; ``ran`` / ``skipped``: runs
    executed now and finished runs found on disk. ``text()`` is the printed summary.
    """

    table: pd.DataFrame
    summary: dict
    paths: dict
    config: BenchConfig | None = None
    ran: int = 0
    skipped: int = 0

    def text(self) -> str:
        from .summary import summary_text
        return summary_text(self.summary)

    def to_json(self) -> str:
        return json.dumps(self.summary, indent=2)


def bench_identity(table: pd.DataFrame) -> str:
    """SHA-256 of ``table`` without :data:`TIMING_COLUMNS`, as ``bench.csv`` writes it."""
    kept = table.drop(columns=[c for c in TIMING_COLUMNS if c in table.columns])
    return hashlib.sha256(kept.to_csv(index=False).encode()).hexdigest()


# ------------------------------------------------------------------------------ the tasks
def _experiment_kwargs(config: BenchConfig, run: BenchRun, run_dir: Path,
                       controller_files: dict) -> dict:
    kwargs = {"experiment": run.protocol, "controller": run.controller, "rig": config.rig,
              "out": str(run_dir), "targets": config.targets if run.protocol == "target" else None,
              "twin_params": config.twin_params, "model": config.model,
              "model_name": config.model_name,
              "controller_config": controller_files.get(run.controller),
              "protocols": config.protocols_file, "seed": run.rig_seed, "progress": False,
              "max_targets": config.max_targets, "twin_sample": run.sample}
    if config.perturbations is not None:
        kwargs["perturbations"] = config.perturbations
    return kwargs


def _task(config, run, out, controller_files) -> dict:
    run_dir = out / "runs" / run.run_id
    return {"run": dataclasses.asdict(run), "run_id": run.run_id, "rig_seed": run.rig_seed,
            "dir": str(run_dir),
            "experiment": _experiment_kwargs(config, run, run_dir, controller_files)}


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


#: Set in a worker process once a run was interrupted: the runs still queued for it return at
#: once (status ``interrupted``) instead of starting.
_WORKER_STOPPED = False


def _worker_init(pids) -> None:
    """Pool worker start-up: report the pid (the caller interrupts the workers by it) and take
    SIGINT as KeyboardInterrupt (the run's safe stop)."""
    import signal
    signal.signal(signal.SIGINT, signal.default_int_handler)
    pids.put(os.getpid())


def _execute(task: dict) -> dict:
    """Run one task (in a worker): the experiment, then ``run.json``; returns the record.

    An interrupt ends the run through the runner's safe stop and returns a record of status
    ``interrupted`` (the run is not finished; a restart redoes it)."""
    global _WORKER_STOPPED
    from ..run import ExperimentConfig, run_experiment
    if _WORKER_STOPPED:
        return {"run_id": task["run_id"], "run": task["run"], "status": "interrupted"}
    finished = run_status(task)
    if finished is not None:
        return finished     # finished meanwhile (another bench process on the same folder)
    run_dir = Path(task["dir"])
    if run_dir.exists():
        shutil.rmtree(run_dir)      # a partial run is redone from scratch
    run_dir.mkdir(parents=True)
    record = {"run_id": task["run_id"], "run": task["run"], "rig_seed": task["rig_seed"],
              "experiment": task["experiment"],
              "worker": f"{socket.gethostname()}:{os.getpid()}"}
    t0 = time.perf_counter()
    try:
        result = run_experiment(ExperimentConfig(**task["experiment"]))
    except KeyboardInterrupt:
        _WORKER_STOPPED = True
        return dict(record, status="interrupted", wall_s=time.perf_counter() - t0)
    except Exception as exc:  # a failed run is a row of the table, not the end of the bench
        message = f"{type(exc).__name__}: {exc}".splitlines()[0]
        (run_dir / "error.txt").write_text(message + "\n")
        return dict(record, status="error", error=message, wall_s=time.perf_counter() - t0)
    wall_s = time.perf_counter() - t0
    cycles = pd.read_csv(result.paths["cycles"], usecols=lambda c: c in (
        "mode", "info_fallback_reason"))
    modes = cycles["mode"].astype(str) if "mode" in cycles else pd.Series([], dtype=str)
    reasons = (cycles["info_fallback_reason"].fillna("").astype(str)
               if "info_fallback_reason" in cycles else pd.Series([], dtype=str))
    record.update(status="ok", wall_s=wall_s,
                  fallbacks=int(modes.str.startswith("fallback-").sum()),
                  late_fallbacks=int(reasons.str.startswith("late").sum()),
                  metrics=json.loads(result.paths["metrics"].read_text()))
    _write_atomic(run_dir / "run.json", json.dumps(record, indent=2) + "\n")
    return record


def run_status(task: dict) -> dict | None:
    """The record of a finished run of ``task`` on disk, else ``None`` (to be (re)done)."""
    run_dir = Path(task["dir"])
    try:
        record = json.loads((run_dir / "run.json").read_text())
        metrics = json.loads((run_dir / "metrics.json").read_text())
    except (OSError, ValueError):
        return None
    if record.get("status") != "ok" or record.get("experiment") != task["experiment"]:
        return None
    needed = ("n_targets", "n_converged", "iterations", "completion_s", "vision", "truth")
    if not all(k in metrics for k in needed) or metrics != record.get("metrics"):
        return None
    if not all(k in metrics[f] for f in ("vision", "truth") for k in METRIC_KEYS):
        return None
    return record


def _row(record: dict) -> dict:
    run = record["run"]
    row = {"run_id": record["run_id"], "controller": run["controller"],
           "protocol": run["protocol"], "sample": run["sample"], "seed": run["seed"],
           "rig_seed": record["rig_seed"], "status": record["status"]}
    m = record.get("metrics")
    if m is None:
        row.update({c: math.nan for c in TABLE_COLUMNS if c not in row})
        row["wall_s"] = record.get("wall_s", math.nan)
        return row
    row.update(n_targets=m["n_targets"], n_converged=m["n_converged"],
               converged_frac=m["n_converged"] / m["n_targets"] if m["n_targets"] else math.nan,
               cycles=m["iterations"], completion_s=m["completion_s"])
    for frame in ("vision", "truth"):
        for key in METRIC_KEYS:
            value = m[frame].get(key)
            row[f"{frame}_{key}"] = math.nan if value is None else value
    row.update(fallbacks=record["fallbacks"], late_fallbacks=record["late_fallbacks"],
               unconverged=unconverged_reasons(m) or math.nan, wall_s=record["wall_s"])
    return row


def unconverged_reasons(metrics: dict) -> str | None:
    """Why the run's unconverged reference points stopped: ``"reason xN; ..."`` (``None``: every
    point converged; an empty cell of ``bench.csv``).

    From the points of ``metrics.json`` (their ``stop_reason``; a run written before the key
    existed counts as ``"unknown"``), the most frequent first.
    """
    counts: dict[str, int] = {}
    for point in metrics.get("targets", []):
        if not point.get("converged"):
            reason = point.get("stop_reason") or "unknown"
            counts[reason] = counts.get(reason, 0) + 1
    if not counts:
        return None
    return "; ".join(f"{r} x{n}" for r, n in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


# ------------------------------------------------------------------------------ controllers
def _shipped_controller_file(name: str) -> Path | None:
    from ... import resources
    for res in resources.names("controllers"):
        if not res.endswith(".yaml") or res.endswith("bench.yaml"):
            continue
        path = resources.path(res)
        with contextlib.suppress(Exception):
            if name in load_yaml_mapping(path):
                return path
    return None


def _controller_files(config: BenchConfig, out: Path) -> dict:
    """Build every controller once (a bad name or file fails here, before any run) and, unless
    ``realtime_deadline``, write a copy of its settings without the wall-clock solve deadline to
    ``DIR/controllers/<name>.yaml`` (a late solve on a loaded machine would change the table)."""
    from ...control import ControlError, controller_names, make_controller
    files = {}
    for name in config.controllers:
        if name not in controller_names():
            raise BenchError(f"bench: unknown controller {name!r}; known: "
                             f"{', '.join(controller_names())}")
        source = config.controller_configs.get(name)
        try:
            controller = make_controller(name, config=source, model_file=config.model,
                                         model_name=config.model_name)
        except (ControlError, ValueError) as exc:
            raise BenchError(f"bench: controller {name!r}: {exc}") from None
        settings = getattr(controller, "settings", None)
        has_deadline = settings is not None and "deadline" in {
            f.name for f in dataclasses.fields(settings)} if dataclasses.is_dataclass(
            settings) else False
        if config.realtime_deadline or not has_deadline:
            if source is not None:
                files[name] = str(source)
            continue
        path = Path(source) if source is not None else _shipped_controller_file(name)
        if path is None:
            raise BenchError(f"bench: no controller file holds a section {name!r}; give "
                             f"controller_configs: {{{name}: FILE.yaml}}")
        section = dict(load_yaml_mapping(path)[name] or {})
        section["deadline"] = _NO_DEADLINE
        target = out / "controllers" / f"{name}.yaml"
        target.parent.mkdir(parents=True, exist_ok=True)
        text = (f"# {name} as in {path}, with the wall-clock solve deadline lifted for the bench "
                f"(realtime_deadline: false)\n" + yaml.safe_dump({name: section}, sort_keys=False))
        if not target.exists() or target.read_text() != text:
            _write_atomic(target, text)
        files[name] = str(target)
    return files


# ------------------------------------------------------------------------------ progress
class _Progress:
    """One line per finished run on stderr: count, the run's outcome, runs per minute, ETA."""

    def __init__(self, total: int, skipped: int, enabled=True, stream=None):
        self.total, self.skipped, self.done = total, skipped, 0
        self.enabled, self.stream = enabled, sys.stderr if stream is None else stream
        self.t0 = time.perf_counter()
        if enabled and total:
            self._write(f"bench: {total + skipped} runs, {skipped} finished before, {total} to run")

    def _write(self, text: str) -> None:
        if callable(self.enabled):
            self.enabled(text)
        else:
            self.stream.write(text + "\n")
            self.stream.flush()

    def __call__(self, record: dict) -> None:
        self.done += 1
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.t0
        rate = self.done / elapsed * 60 if elapsed > 0 else math.nan
        eta = (self.total - self.done) / rate if rate > 0 else math.nan
        run = record["run"]
        if record["status"] == "ok":
            m = record["metrics"]
            what = (f"{m['n_converged']}/{m['n_targets']} converged, {m['iterations']} cycles, "
                    f"truth MAE {m['truth']['mae_mm']:.3f} mm")
        else:
            what = f"FAILED ({record.get('error', '')})"
        self._write(f"bench [{self.done:{len(str(self.total))}d}/{self.total}] {run['protocol']} "
                    f"{run['controller']} sample {run['sample']} seed {run['seed']}: {what}, "
                    f"{record['wall_s']:.1f} s | {rate:.2f} runs/min, ETA {eta:.1f} min")


# ------------------------------------------------------------------------------ backends
def _run_pool(tasks, workers: int, on_done) -> None:
    if workers == 1:
        for task in tasks:
            on_done(_execute(task))
        return
    import multiprocessing
    import signal
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool
    # fork where there is one: a worker starts without re-importing the caller's script, so a
    # script need not guard run_bench with `if __name__ == "__main__"` (spawn elsewhere)
    method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
    context = multiprocessing.get_context(method)
    pids = context.SimpleQueue()
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=context,
                               initializer=_worker_init, initargs=(pids,))
    futures = []
    try:
        futures = [pool.submit(_execute, task) for task in tasks]
        for future in as_completed(futures):
            on_done(future.result())
    except KeyboardInterrupt:
        # Ctrl-C reaches the workers with the terminal's process group; `kill -INT` of this
        # process alone does not: pass it on, so the running runs safe-stop now and the queued
        # ones do not start
        for future in futures:
            future.cancel()
        while not pids.empty():
            with contextlib.suppress(OSError):
                os.kill(pids.get(), signal.SIGINT)
        raise
    except BrokenProcessPool:
        raise BenchError("bench: a worker process died; the finished runs are kept, run the "
                         "same bench again to do the rest") from None
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _run_dask(tasks, workers: int | None, scheduler: str, on_done) -> None:
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise BenchError("bench: --scheduler needs dask.distributed (pip install "
                         "'mammobot-oc[dask]')") from None
    import logging
    import uuid
    cluster = None
    if scheduler == "local":
        try:
            cluster = LocalCluster(n_workers=workers or 2, threads_per_worker=1, processes=True,
                                   dashboard_address=":0", silence_logs=logging.ERROR)
        except RuntimeError as exc:
            # Dask starts its workers by spawn: they import the caller's __main__ again
            raise BenchError(f"bench: the Dask LocalCluster did not start ({exc}); a script "
                             f"that runs a bench on Dask must call it under "
                             f"`if __name__ == \"__main__\":`") from None
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout="30s")
        except (OSError, ValueError) as exc:
            raise BenchError(f"bench: cannot reach the Dask scheduler {scheduler!r}: "
                             f"{exc}") from None
    token = uuid.uuid4().hex[:8]
    try:
        futures = [client.submit(_execute, task, key=f"mammobot-bench-{task['run_id']}-{token}",
                                 pure=False) for task in tasks]
        for future in as_completed(futures):
            on_done(future.result())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# ------------------------------------------------------------------------------ the bench
def run_bench(config: BenchConfig, *, out, workers: int | None = None,
              scheduler: str | None = None, progress=True, execute: bool = True) -> BenchResult:
    """Run (or resume) the bench ``config`` into the folder ``out``.

    Parameters
    ----------
    config : BenchConfig
        From :func:`~.config.load_bench_config`.
    out : path
        The bench folder: ``bench.csv``, ``summary.json``, ``bench.yaml``, ``figures/*.png``,
        ``runs/<run_id>/``.
    workers : int, optional
        Processes of the local pool (default: the CPU count, at most one per run; ``1`` runs in
        this process), or the number of workers of a Dask ``LocalCluster``.
    scheduler : str, optional
        ``"local"`` (a Dask ``LocalCluster``) or a Dask scheduler address
        (``tcp://host:8786``; ``out`` must then be on a file system the workers share).
        ``None``: the local process pool. Dask is imported only here.
    progress : bool or callable
        One line per finished run on stderr (a callable gets the lines instead).
    execute : bool
        ``False``: run nothing, only assemble ``bench.csv``, ``summary.json`` and the figures
        from the runs finished so far (a report on a bench still running or stopped early).
    """
    if not isinstance(config, BenchConfig):
        raise BenchError(f"run_bench: expected a BenchConfig, got {type(config).__name__}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise BenchError(f"run_bench: workers must be a positive integer, got {workers!r}")
    if config.perturbations is not None:
        # read once here: a bad profile fails before any run (each run reads it again)
        from ...rig import RigError, load_perturbations
        try:
            load_perturbations(config.perturbations)
        except RigError as exc:
            raise BenchError(f"bench: perturbations: {exc}") from None
    out = Path(out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    _write_atomic(out / "bench.yaml", yaml.safe_dump({"bench": config.to_dict()},
                                                     sort_keys=False))
    controller_files = _controller_files(config, out)
    runs = bench_runs(config)
    tasks = [_task(config, run, out, controller_files) for run in runs]
    records: dict[int, dict] = {}
    pending = []
    for run, task in zip(runs, tasks):
        record = run_status(task)
        if record is None:
            pending.append(task)
        else:
            records[run.index] = record
    skipped = len(records)
    if not execute:
        pending = []
    # whole samples finish in turn: the controllers and protocols of one (sample, seed) side by
    # side, so a bench stopped early holds complete pairs of the first samples
    pending.sort(key=lambda t: (t["run"]["sample"], t["run"]["seed"], t["run"]["protocol"],
                                t["run"]["index"]))
    report = _Progress(len(pending), skipped, enabled=progress)

    stopped = []

    def on_done(record: dict) -> None:
        if record["status"] == "interrupted":
            stopped.append(record["run_id"])
            return
        # the record as it reads back from run.json (one path for fresh and resumed runs)
        record = json.loads(json.dumps(record))
        records[record["run"]["index"]] = record
        report(record)

    failure = None
    try:
        if pending:
            if scheduler is None:
                n = workers or max(1, min(os.cpu_count() or 1, len(pending)))
                _run_pool(pending, n, on_done)
            else:
                _run_dask(pending, workers, scheduler, on_done)
        if stopped:
            raise KeyboardInterrupt(f"{len(stopped)} runs interrupted")
    except (KeyboardInterrupt, BenchError) as exc:
        failure = exc
    # what finished is written whatever happened to the rest
    result = _finish(config, out, runs, records, ran=len(records) - skipped, skipped=skipped)
    if failure is not None:
        if isinstance(failure, KeyboardInterrupt):
            print(f"bench: interrupted; {len(records)} of {len(runs)} runs finished and kept in "
                  f"{out}/bench.csv; run the same bench again to do the rest", file=sys.stderr)
        raise failure
    return result


def _finish(config, out, runs, records, *, ran, skipped) -> BenchResult:
    from .figures import bench_figures
    from .summary import summarize
    rows = [_row(records[run.index]) for run in runs if run.index in records]
    table = pd.DataFrame(rows, columns=list(TABLE_COLUMNS))
    paths = {"table": out / "bench.csv", "summary": out / "summary.json",
             "config": out / "bench.yaml", "runs": out / "runs"}
    _write_atomic(paths["table"], table.to_csv(index=False))
    summary = summarize(table, config, n_runs=len(runs))
    summary["identity"] = {"sha256": bench_identity(table), "excluded_columns":
                           list(TIMING_COLUMNS)}
    _write_atomic(paths["summary"], json.dumps(summary, indent=2, allow_nan=True) + "\n")
    figures = out / "figures"
    figures.mkdir(exist_ok=True)
    for name, fig in bench_figures(table, config).items():
        path = figures / f"{name}.png"
        fig.savefig(path, dpi=110)
        paths[name] = path
    return BenchResult(table, summary, paths, config, ran=ran, skipped=skipped)
