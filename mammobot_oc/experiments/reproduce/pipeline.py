"""``run_reproduce``: the paper's whole study on a simulated rig, one folder, one report.

Steps, in order (each in its own folder below ``out``; see :mod:`.steps` for resumability):

1. ``identification/``: Table II and Fig. 5, as ``mammobot-oc identify`` does
   (:func:`mammobot_oc.identification.run_table2`); its ``params.yaml`` is the model every
   controller below uses;
2. ``errata/``: the printed paper's inconsistencies re-checked (:mod:`.errata`);
3. ``target/<controller>/``: target positioning with every controller of Fig. 6 and the MPC
   (Table III, Figs. 6-7); ``square/<c>/``, ``circle/<c>/`` (Table IV, Fig. 8);
   ``phantom/<c>/`` (Fig. 10): :func:`mammobot_oc.experiments.run_experiment` each, run by up to
   ``workers`` processes at once;
4. ``bench/``: the MPC against the switching controller over sampled twins (optional);
5. ``report.md`` and ``report.html`` (always rewritten from the files; :mod:`.report`).

The protocol placement of the run (the shipped one with the size of the chosen settings) is
written to ``protocols.yaml`` and passed to every experiment.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import functools
import json
import math
import multiprocessing
import os
import signal
import sys
import time
from pathlib import Path
from typing import Callable

from .config import ReproduceConfig, ReproduceError, load_reproduce_config
from .steps import Step, clear_step, file_digest, is_complete, write_manifest

__all__ = ["run_reproduce", "ReproduceResult", "StepOutcome", "plan_steps", "RIGS"]

#: The rig of a run: the truth observer (``sim``) or rendered stereo vision (``vision-sim``).
RIGS = {False: "sim", True: "vision-sim"}

#: Version of each step's output format, part of its spec: a change of what a step writes bumps
#: it, so a re-run with the new code redoes that step instead of keeping the old files.
STEP_FORMAT = {"identification": 1, "errata": 2, "experiment": 1, "bench": 1}

_EXPERIMENT_OUTPUTS = ("metrics.json", "cycles.csv", "config.yaml", "summary.json",
                       "figures/*.png")


@dataclasses.dataclass(frozen=True)
class StepOutcome:
    name: str
    status: str                 # ran | skipped | failed | not-run
    wall_s: float
    message: str = ""


@dataclasses.dataclass(frozen=True, eq=False)
class ReproduceResult:
    out: Path
    steps: tuple[StepOutcome, ...]
    paths: dict
    wall_s: float

    @property
    def failed(self) -> tuple[StepOutcome, ...]:
        return tuple(s for s in self.steps if s.status == "failed")

    def table(self) -> str:
        lines = [f"{'step':<34}{'status':<10}{'wall s':>8}  note"]
        for s in self.steps:
            lines.append(f"{s.name:<34}{s.status:<10}{s.wall_s:8.1f}  {s.message}")
        lines.append(f"total {self.wall_s:.1f} s wall; report: {self.paths.get('report_md')}")
        return "\n".join(lines)

    def to_json(self) -> str:
        return json.dumps({"out": str(self.out), "wall_s": self.wall_s,
                           "steps": [dataclasses.asdict(s) for s in self.steps],
                           "paths": {k: str(v) for k, v in self.paths.items()}}, indent=2)


# ----------------------------------------------------------------------------- progress
class _Prefixed:
    """A text stream that starts every line with a label (workers share one terminal)."""

    def __init__(self, stream, label: str):
        self._stream, self._label, self._at_start = stream, label, True

    def write(self, text: str) -> int:
        out = []
        for piece in text.splitlines(keepends=True):
            if self._at_start:
                out.append(self._label)
            out.append(piece)
            self._at_start = piece.endswith("\n")
        self._stream.write("".join(out))
        return len(text)

    def flush(self) -> None:
        self._stream.flush()

    def isatty(self) -> bool:
        return False


def _labelled(label: str, action: Callable[[], object], progress: bool):
    """Run ``action`` with stderr prefixed by ``[label]`` (or silenced without progress);
    returns (its summary, its wall time in s)."""
    old = sys.stderr
    sys.stderr = _Prefixed(old, f"  [{label}] ") if progress else open(os.devnull, "w")
    started = time.perf_counter()
    try:
        return action() or {}, time.perf_counter() - started
    finally:
        if not progress:
            sys.stderr.close()
        sys.stderr = old


# ----------------------------------------------------------------------------- actions
def _identify(folder: str) -> dict:
    from ...identification.study import StudyConfig, run_table2
    study = run_table2(StudyConfig(out=folder),
                       progress=lambda m: print(m, file=sys.stderr, flush=True))
    study.write()
    return {"models": len(study.results)}


def _errata(params: str, folder: str) -> dict:
    from .errata import write_errata
    write_errata(params, Path(folder) / "errata.json")
    return {}


def _experiment(kind: str, controller: str, rig: str, folder: str, params: str, protocols: str,
                seed: int) -> dict:
    from ..run import ExperimentConfig, run_experiment
    result = run_experiment(ExperimentConfig(kind, controller=controller, rig=rig, out=folder,
                                             model=params, protocols=protocols, seed=seed,
                                             progress=True))
    m = result.metrics
    return {"converged": f"{m['n_converged']}/{m['n_targets']}",
            "truth_mae_mm": m["truth"]["mae_mm"], "cycles": m["iterations"]}


def _bench(config: ReproduceConfig, rig: str, folder: str, params: str, protocols: str,
           seed: int, workers: int) -> dict:
    from ..bench import load_bench_config, run_bench
    bench_config = load_bench_config(
        None, samples=config.bench_samples,
        seeds=tuple(range(seed, seed + config.bench_seeds)),
        controllers=tuple(config.bench_controllers), protocols=tuple(config.bench_protocols),
        max_targets=config.bench_max_targets, rig=rig, model=params, protocols_file=protocols)
    result = run_bench(bench_config, out=folder, workers=workers, progress=True)
    table = result.table
    failed = int((table["status"] != "ok").sum()) if "status" in table else 0
    return {"runs": int(len(table)), "failed": failed}


def bench_available() -> bool:
    """Has the experiments layer a bench (``mammobot_oc.experiments.bench``) with ``run_bench``?"""
    try:
        from .. import bench as bench_module
    except ImportError:
        return False
    return hasattr(bench_module, "run_bench") and hasattr(bench_module, "load_bench_config")


# ----------------------------------------------------------------------------- plan
def _protocols_for(config: ReproduceConfig):
    """The shipped protocols with this run's size (grid count, square step, circle steps)."""
    from ..protocols import load_protocols
    protocols = load_protocols(None)
    nx, ny = config.grid
    grid = protocols.grid

    def axis(extent, n):
        if n == 1:            # one target: the middle of the extent
            mid = 0.5 * (extent[0] + extent[1])
            return (mid, mid)
        return tuple(extent)

    protocols = dataclasses.replace(
        protocols, grid=grid.replace(x=axis(grid.x, nx), y=axis(grid.y, ny), nx=nx, ny=ny))
    if config.square_spacing is not None:
        protocols = dataclasses.replace(
            protocols, square=protocols.square.replace(spacing=config.square_spacing))
    if config.circle_points is not None:
        protocols = dataclasses.replace(
            protocols, circle=protocols.circle.replace(points=config.circle_points))
    if config.phantom_spacing is not None:
        protocols = dataclasses.replace(
            protocols, phantom=protocols.phantom.replace(spacing=config.phantom_spacing))
    return protocols


def plan_steps(config: ReproduceConfig, out: Path, *, rig: str, seed: int, workers: int,
               bench: bool | None = None) -> tuple[list[Step], dict]:
    """The steps of a run (identification, errata, experiments, bench) and shared paths.

    The experiment steps' specs hold the SHA-256 of the identification's ``params.yaml``; it is
    known only once the identification step is complete, so the caller re-plans after it (the
    ``params_sha256`` placeholder is ``None`` before).
    """
    from ...identification import default_dataset_path
    out = Path(out)
    paths = {"params": out / "identification" / "params.yaml",
             "protocols": out / "protocols.yaml"}
    protocols = _protocols_for(config)
    placement = protocols.to_dict()
    params_sha = file_digest(paths["params"]) if paths["params"].exists() else None
    steps = [Step("identification", out / "identification",
                  {"kind": "identification", "format": STEP_FORMAT["identification"],
                   "dataset_sha256": file_digest(default_dataset_path())},
                  functools.partial(_identify, str(out / "identification")),
                  ("table2.csv", "params.yaml", "fits.json", "residuals.csv", "fig5.png"),
                  "Table II, Fig. 5"),
             Step("errata", out / "errata", {"kind": "errata", "format": STEP_FORMAT["errata"],
                                             "params_sha256": params_sha},
                  functools.partial(_errata, str(paths["params"]), str(out / "errata")),
                  ("errata.json",), "the print's inconsistencies re-checked")]
    groups = (("target", config.target_controllers, "grid", "Table III, Figs. 6-7"),
              ("square", config.trajectory_controllers, "square", "Table IV, Fig. 8"),
              ("circle", config.trajectory_controllers, "circle", "Table IV, Fig. 8"),
              ("phantom", config.phantom_controllers, "phantom", "Fig. 10"))
    for kind, controllers, section, title in groups:
        for controller in controllers:
            folder = out / kind / controller
            spec = {"kind": kind, "format": STEP_FORMAT["experiment"],
                    "controller": controller, "rig": rig, "seed": seed,
                    "params_sha256": params_sha, "placement": placement[section],
                    "stop": placement["stop"]}
            steps.append(Step(f"{kind}/{controller}", folder, spec,
                              functools.partial(_experiment, kind, controller, rig, str(folder),
                                                str(paths["params"]), str(paths["protocols"]),
                                                seed),
                              _EXPERIMENT_OUTPUTS, title))
    use_bench = config.bench if bench is None else bench
    if use_bench:
        spec = {"kind": "bench", "format": STEP_FORMAT["bench"], "rig": rig, "seed": seed,
                "params_sha256": params_sha, "samples": config.bench_samples,
                "placement": {k: placement[k if k != "target" else "grid"]
                              for k in config.bench_protocols},
                "stop": placement["stop"], "seeds": config.bench_seeds,
                "controllers": list(config.bench_controllers),
                "protocols": list(config.bench_protocols),
                "max_targets": config.bench_max_targets}
        steps.append(Step("bench", out / "bench", spec,
                          functools.partial(_bench, config, rig, str(out / "bench"),
                                            str(paths["params"]), str(paths["protocols"]), seed,
                                            workers),
                          ("bench.csv", "summary.json"), "MPC against switching",
                          clear=False))
    return steps, {"protocols_obj": protocols, **paths}


# ----------------------------------------------------------------------------- run
def _say(message: str, progress: bool) -> None:
    if progress:
        print(message, file=sys.stderr, flush=True)


def _note(summary: dict) -> str:
    if "converged" in summary:
        mae = summary.get("truth_mae_mm")
        mae_text = "n/a" if mae is None or not math.isfinite(mae) else f"{mae:.3f} mm"
        return (f"{summary['converged']} converged, truth MAE {mae_text}, "
                f"{summary['cycles']} cycles")
    return ", ".join(f"{k} {v}" for k, v in summary.items())


def _pool(workers: int):
    methods = multiprocessing.get_all_start_methods()
    context = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
    return concurrent.futures.ProcessPoolExecutor(max_workers=workers, mp_context=context)


def default_workers() -> int:
    """Processes that run experiments at once: 2, or 1 on a single core."""
    return max(1, min(2, os.cpu_count() or 1))


def run_reproduce(config: ReproduceConfig | None = None, *, out: str | Path = "results/reproduce",
                  vision: bool = False, seed: int = 0, workers: int | None = None,
                  bench: bool | None = None, fresh: bool = False, progress: bool = True,
                  section: str = "default") -> ReproduceResult:
    """Run (or resume) the study into ``out`` and write ``report.md`` / ``report.html``.

    Parameters
    ----------
    config
        The run's size (default: the shipped ``default`` section).
    vision
        Run on ``vision-sim`` (rendered stereo frames, tracker, registration) instead of ``sim``.
    workers
        Experiment processes at once (default :func:`default_workers`); 1 runs them in this
        process.
    bench
        Override the settings' ``bench`` (the bench is skipped, with a note in the report, when
        the experiments layer has none).
    fresh
        Re-run every step even when its outputs are complete.
    section
        The settings' name, recorded in the report.
    """
    t0 = time.perf_counter()
    config = load_reproduce_config() if config is None else config
    workers = default_workers() if workers is None else int(workers)
    if workers < 1:
        raise ReproduceError(f"workers must be at least 1, got {workers}")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ReproduceError(f"--out {out}: exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    rig = RIGS[bool(vision)]
    want_bench = config.bench if bench is None else bench
    bench_note = ""
    if want_bench and not bench_available():  # an older experiments layer
        want_bench, bench_note = False, "no bench in this version (mammobot_oc.experiments.bench)"
    run_info = {"section": section, "rig": rig, "seed": seed, "workers": workers,
                "config": config.to_dict(), "bench_note": bench_note}

    def plan():
        return plan_steps(config, out, rig=rig, seed=seed, workers=workers, bench=want_bench)

    steps, paths = plan()
    paths["protocols_obj"].to_yaml(paths["protocols"])
    outcomes: dict[str, StepOutcome] = {}
    total = len(steps)
    index = {s.name: i + 1 for i, s in enumerate(steps)}

    def tag(name):
        return f"[{index[name]}/{total}] {name}"

    def check(step) -> bool:
        if fresh:
            return False
        complete, why = is_complete(step)
        if complete:
            outcomes[step.name] = StepOutcome(step.name, "skipped", 0.0,
                                              "complete (step.json matches)")
            _say(f"{tag(step.name)}: complete, skipped (its step.json matches)", progress)
        elif why != "not run yet":
            _say(f"{tag(step.name)}: {why}: running again", progress)
        return complete

    def finish(step, wall, summary):
        write_manifest(step, wall, summary)
        outcomes[step.name] = StepOutcome(step.name, "ran", wall, _note(summary))
        _say(f"{tag(step.name)}: done in {wall:.1f} s: {_note(summary)}", progress)

    def fail(step, started, exc):
        wall = time.perf_counter() - started
        message = f"{type(exc).__name__}: {exc}".splitlines()[0]
        outcomes[step.name] = StepOutcome(step.name, "failed", wall, message)
        _say(f"{tag(step.name)}: FAILED after {wall:.1f} s: {message}", progress)

    def run_inline(step):
        if check(step):
            return
        if step.clear:
            clear_step(step, out)
        else:       # the step resumes itself (the bench compares its own settings per run)
            step.folder.mkdir(parents=True, exist_ok=True)
        _say(f"{tag(step.name)}: running ({step.title})", progress)
        started = time.perf_counter()
        try:
            summary, wall = _labelled(step.name, step.action, progress)
        except Exception as exc:  # noqa: BLE001 (a failed step is reported; the others run)
            fail(step, started, exc)
            return
        finish(step, wall, summary)

    try:
        # identification first: every later step's spec holds its params.yaml's hash
        run_inline(steps[0])
        steps, paths = plan()
        if outcomes["identification"].status == "failed":
            for step in steps[1:]:
                outcomes[step.name] = StepOutcome(step.name, "not-run", 0.0,
                                                  "the identification failed")
        else:
            run_inline(steps[1])
            experiments = [s for s in steps[2:] if s.name != "bench"]
            _run_experiments(experiments, workers, out, progress, check, finish, fail, tag)
            for step in steps:
                if step.name == "bench":
                    run_inline(step)
    except KeyboardInterrupt:
        _say("interrupted: the finished steps are kept (their step.json); a re-run resumes "
             "with the others", progress)
        raise
    from .report import write_report
    done = tuple(outcomes.get(s.name, StepOutcome(s.name, "not-run", 0.0)) for s in steps)
    run_info["steps"] = [dataclasses.asdict(s) for s in done]
    run_info["wall_s"] = time.perf_counter() - t0
    _say(f"writing the report into {out}/", progress)
    report_paths = write_report(out, run_info)
    paths = {k: v for k, v in paths.items() if k != "protocols_obj"}
    paths.update(report_paths)
    return ReproduceResult(out, done, paths, time.perf_counter() - t0)


def _run_experiments(steps, workers, out, progress, check, finish, fail, tag) -> None:
    todo = [s for s in steps if not check(s)]
    for step in todo:
        clear_step(step, out)
    if workers == 1 or len(todo) <= 1:
        for step in todo:
            _say(f"{tag(step.name)}: running ({step.title})", progress)
            started = time.perf_counter()
            try:
                summary, wall = _labelled(step.name, step.action, progress)
            except Exception as exc:  # noqa: BLE001
                fail(step, started, exc)
                continue
            finish(step, wall, summary)
        return
    pool = _pool(workers)
    try:
        futures = {}
        for step in todo:
            futures[pool.submit(_labelled, step.name, step.action, progress)] = (
                step, time.perf_counter())
        _say(f"running {len(todo)} experiments, {workers} at once", progress)
        for future in concurrent.futures.as_completed(futures):
            step, started = futures[future]
            try:
                summary, wall = future.result()
            except Exception as exc:  # noqa: BLE001
                fail(step, started, exc)
                continue
            finish(step, wall, summary)
    except KeyboardInterrupt:
        # a Ctrl-C at the terminal reaches the workers too; a SIGTERM reaches only this process:
        # pass it on, so that every running experiment ends in its safe stop with its log kept
        for child in multiprocessing.active_children():
            try:
                os.kill(child.pid, signal.SIGINT)
            except OSError:
                pass
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)
