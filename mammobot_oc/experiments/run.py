"""One experiment, one folder: ``metrics.json``, ``cycles.csv``, ``config.yaml``, ``figures/``.

::

    from mammobot_oc.experiments import ExperimentConfig, run_experiment
    result = run_experiment(ExperimentConfig("target", controller="switching", out="out/grid"))
    print(result.table())

The rig comes from :func:`mammobot_oc.rig.load_rig` (``sim`` by default); the controller from
:func:`mammobot_oc.control.make_controller` on the identified model (``--model params.yaml``, or
the shipped dataset fitted). ``summary.json`` beside ``metrics.json`` keeps what the issue's
metrics do not name: the stop reason per target, the chatter counts, the paper's figures.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from ..control import Progress, Reference, make_controller, run
from .figures import fig_converged, fig_modes, fig_phantom, fig_positioning, fig_trajectory
from .metrics import PAPER, chattiest_target, chatter_stats, compute_metrics, stage_stats
from .protocols import EXPERIMENTS, ExperimentError, load_protocols, targets_from_csv

__all__ = ["ExperimentConfig", "ExperimentResult", "run_experiment", "phantom_penetrations"]


@dataclasses.dataclass(frozen=True)
class ExperimentConfig:
    """Everything one experiment runs with (written to ``config.yaml``)."""

    experiment: str
    controller: str = "switching"
    rig: str = "sim"
    out: str = "results/experiment"
    targets: str | None = None          # CSV x_mm, y_mm (target experiment only)
    twin_params: str | None = None
    model: str | None = None            # params.yaml of `mammobot-oc identify`
    model_name: str | None = None
    controller_config: str | None = None
    protocols: str | None = None
    seed: int = 0
    progress: bool = True
    max_targets: int | None = None      # run only the first N points (quick looks, tests)
    twin_sample: int | None = None      # twin parameters drawn by sample_twin_params(N, base)
    perturbations: str | None = None    # perturbation profiles (YAML, rig.load_perturbations)

    def __post_init__(self):
        if self.experiment not in EXPERIMENTS:
            raise ExperimentError(f"unknown experiment {self.experiment!r}; one of "
                                  f"{', '.join(EXPERIMENTS)}")
        if self.targets is not None and self.experiment != "target":
            raise ExperimentError("--targets FILE.csv applies to the target experiment only")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ExperimentError(f"seed must be a non-negative integer, got {self.seed!r}")
        if self.twin_sample is not None and (isinstance(self.twin_sample, bool) or not isinstance(
                self.twin_sample, int) or self.twin_sample < 0):
            raise ExperimentError(f"twin_sample must be a non-negative integer or None, got "
                                  f"{self.twin_sample!r}")


@dataclasses.dataclass(frozen=True, eq=False)
class ExperimentResult:
    config: ExperimentConfig
    metrics: dict
    summary: dict
    paths: dict

    def table(self) -> str:
        m, paper = self.metrics, PAPER.get(self.config.experiment, {})
        passed = self.summary.get("stop_reasons", []).count("passed")
        reached = (f"{m['n_converged']}/{m['n_targets']} reached ({passed} waypoints passed, "
                   f"{m['n_converged'] - passed} converged)" if passed else
                   f"{m['n_converged']}/{m['n_targets']} converged")
        lines = [f"{m['experiment']} with {m['controller']} on {m['rig']}: "
                 f"{reached}, {m['iterations']} cycles, "
                 f"{_f(m['completion_s'], 1)} s (rig clock)",
                 f"{'':26s}{'vision':>10s}{'truth':>10s}{'paper':>10s}"]
        for key in ("mae_mm", "mae_pct_arc", "sigma_mm", "sigma_pct_arc", "norm_err_pct_diag",
                    "mean_sheath_catheter_mm"):
            lines.append(f"{key:26s}{_f(m['vision'][key]):>10s}{_f(m['truth'][key]):>10s}"
                         f"{_f(paper.get(key)):>10s}")
        for key in ("iterations", "completion_s"):
            if key in paper:
                lines.append(f"{key:26s}{_f(m[key], 1):>10s}{'':>10s}{_f(paper[key], 1):>10s}")
        ch = self.summary.get("chatter", {})
        if ch:
            lines.append(f"modes: {ch['modes']}; mode switches {ch['mode_switches']}, "
                         f"deflect<->proportional flips {ch['deflect_proportional_flips']}, "
                         f"tendon reversals {ch['tendon_reversals']}")
        pen = self.summary.get("penetrations")
        if pen:
            for b, p in pen.items():
                head = (f"{b}: reached {', '.join(p['reached']) or 'none'}" if b == "total" else
                        f"{b}: " + (f"reached {p['reached']} (final truth error "
                                    f"{_f(p['final_truth_error_mm'])} mm), " if "reached" in p
                                    else ""))
                lines.append(f"{head}{', ' if b == 'total' else ''}{p['count']} wall penetrations "
                             f"(max {_f(p['max_depth_mm'])} mm, {p['cycles_outside']} cycles "
                             f"outside), {p['cycles']} cycles, {_f(p['time_s'], 1)} s"
                             + (f"; fewest cycles at full insertion {p['bound_cycles']} "
                                f"({_f(p['bound_s'], 0)} s)" if "bound_cycles" in p else ""))
        lines.append("per target: " + ", ".join(
            f"{i}:{'ok' if t['converged'] else 'NO'}/{t['cycles']}/{_f(t['truth_error_mm'], 2)}"
            for i, t in enumerate(m["targets"])) + "  (index:converged/cycles/truth mm)")
        return "\n".join(lines)

    def to_json(self) -> str:
        return json.dumps(self.metrics, indent=2)


def _f(v, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    return f"{v:.{digits}f}"


def _reference(config: ExperimentConfig, protocols) -> tuple[Reference, float]:
    kind = config.experiment
    if kind == "target":
        ref = targets_from_csv(config.targets) if config.targets else protocols.grid.reference()
        if config.targets:
            pts = ref.points[:, :2] * 1e3
            diagonal = float(np.hypot(*(pts.max(0) - pts.min(0)))) or protocols.grid.diagonal * 1e3
        else:
            diagonal = protocols.grid.diagonal * 1e3
    else:
        proto = getattr(protocols, kind)
        ref = proto.reference()
        diagonal = getattr(proto, "diagonal", None)
        if diagonal is not None:
            diagonal *= 1e3
        else:
            pts = ref.points[:, :2] * 1e3
            diagonal = float(np.hypot(*(pts.max(0) - pts.min(0))))
    if config.max_targets is not None:
        ref = ref.subset(int(config.max_targets))
    return ref, diagonal


def phantom_penetrations(cycles: pd.DataFrame, phantom, groups, limits=None) -> dict:
    """Per leg of the phantom's reference (a branch, or the way back from one) and in total.

    The catheter tip's path (truth, else vision) against the duct's walls (the union of every
    branch's lumen, the tip's body of radius ``phantom.tip_radius``): ``count`` (entries past a
    wall), ``max_depth_mm``, ``cycles_outside``; ``cycles`` and ``time_s`` (rig clock, the leg's
    first observation to its last); for a branch ``reached`` (its last point converged) and the
    final errors. ``total`` adds, with the rig's ``limits``, ``bound_cycles``/``bound_s``: the
    fewest duty cycles the reference's arc-length changes need at the full insertion per cycle.
    """
    from ..control import cc_config
    labels = np.asarray(groups)
    steps = cycles[~cycles["mode"].isin(["stopped"])]
    steps = steps[steps["target"].notna()]
    step_labels = labels[steps["target"].to_numpy(int)]
    cols = ("truth_catheter_x_mm", "truth_catheter_y_mm")
    if not steps[cols[0]].notna().any():
        cols = ("obs_catheter_x_mm", "obs_catheter_y_mm")
    ends = phantom.ends()

    def walls(part):
        pts = part[list(cols)].to_numpy(float)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        depth = phantom.penetration_m(pts * 1e-3) * 1e3 if len(pts) else np.array([])
        inside = depth > 0
        count = int(np.sum(inside[1:] & ~inside[:-1]) + (inside[0] if len(inside) else 0))
        t = part["t_obs_s"].to_numpy(float)
        return {"count": count, "max_depth_mm": float(depth.max()) if len(depth) else 0.0,
                "cycles_outside": int(inside.sum()), "cycles": int((part["mode"] != "end").sum()),
                "time_s": float(t[-1] - t[0]) if len(t) else 0.0}

    out = {}
    for label in dict.fromkeys(labels.tolist()):
        part = steps[step_labels == label]
        entry = walls(part)
        if label in ends:
            last = part[(part["mode"] == "end") & (part["target"] == ends[label])]
            entry["reached"] = bool(len(last) and last["stop_reason"].iloc[-1] == "converged")
            entry["final_error_mm"] = float(last["error_mm"].iloc[-1]) if len(last) else None
            entry["final_truth_error_mm"] = (float(last["truth_error_mm"].iloc[-1])
                                             if len(last) else None)
        out[label] = entry
    total = walls(steps)
    total["reached"] = [b for b in phantom.names if out.get(b, {}).get("reached")]
    if limits is not None and len(labels):
        pts = phantom.points_m()[:len(labels)]
        arcs = np.array([cc_config(float(x), float(y))[0] for x, y in pts])
        travel = float(arcs[0] + np.sum(np.abs(np.diff(arcs))))
        bound = int(math.ceil(travel / limits.insert_per_cycle_m))
        total.update(arc_travel_mm=travel * 1e3, bound_cycles=bound,
                     bound_s=bound * limits.cycle_duration_s)
    out["total"] = total
    return out


def _twin_params(config: ExperimentConfig):
    """The twin parameters of the run: ``twin_params`` (else the rig file's twin), drawn anew
    from :data:`~mammobot_oc.twin.PARAM_RANGES` when ``twin_sample`` is set; ``None``: the rig's."""
    if not config.twin_params and config.twin_sample is None:
        return None
    from ..twin import load_twin_params, sample_twin_params
    if config.twin_params:
        base = load_twin_params(config.twin_params)
    else:
        from ..rig import load_rig
        # the rig's own twin file is the base of the draw (nothing is opened by load_rig)
        twin_file = load_rig(config.rig).spec.twin_file
        base = load_twin_params(twin_file) if twin_file is not None else load_twin_params()
    if config.twin_sample is None:
        return base
    return sample_twin_params(config.twin_sample, base)


def run_experiment(config: ExperimentConfig) -> ExperimentResult:
    """Run one experiment and write its folder; see the module docstring."""
    protocols = load_protocols(config.protocols)
    reference, diagonal = _reference(config, protocols)
    # read before the controller is built (it may fit a model): a bad file fails at once
    perturbations = _perturbations(config.perturbations) if config.perturbations else None
    controller = make_controller(config.controller, config=config.controller_config,
                                 model_file=config.model, model_name=config.model_name)
    out = Path(config.out)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    paths = {"cycles": out / "cycles.csv", "metrics": out / "metrics.json",
             "config": out / "config.yaml", "summary": out / "summary.json"}
    paths["log"] = out / "executor.log"
    # the executor's clip/refusal warnings go to DIR/executor.log (they are flagged per cycle in
    # cycles.csv too), not to the terminal under the progress bar
    handler = logging.FileHandler(paths["log"], mode="w")
    handler.setFormatter(logging.Formatter("%(asctime)s %(name)s %(levelname)s %(message)s"))
    package_logger = logging.getLogger("mammobot_oc")
    package_logger.addHandler(handler)
    try:
        return _run(config, protocols, reference, diagonal, controller, out, paths, perturbations)
    finally:
        package_logger.removeHandler(handler)
        handler.close()


def _run(config, protocols, reference, diagonal, controller, out, paths,
         perturbations=None) -> ExperimentResult:
    from ..rig import load_rig
    rig_kwargs = {"seed": config.seed}
    twin = _twin_params(config)
    if twin is not None:
        rig_kwargs["twin_params"] = twin
    if perturbations is not None:
        rig_kwargs["perturbations"] = perturbations
    with load_rig(config.rig, **rig_kwargs) as rig:
        record = {"experiment": dataclasses.asdict(config),
                  "controller": controller.describe() if hasattr(controller, "describe") else
                  {"name": controller.name},
                  "limits": rig.limits.to_dict() if hasattr(rig.limits, "to_dict") else {},
                  "protocols": protocols.to_dict(),
                  "protocols_file": str(config.protocols or "shipped"),
                  "reference_mm": (reference.points[:, :2] * 1e3).round(4).tolist()}
        if perturbations is not None:
            record["perturbations"] = _perturbation_record(rig)
        paths["config"].write_text(yaml.safe_dump(record, sort_keys=False))
        result = run(rig, controller, reference, log=paths["cycles"], rules=protocols.stop,
                     progress=Progress(len(reference), enabled=config.progress))
        limits = rig.limits
    cycles = pd.read_csv(paths["cycles"])
    metrics = compute_metrics(result, cycles, experiment=config.experiment, rig=str(config.rig),
                              diagonal_mm=diagonal)
    k_p = getattr(getattr(controller, "settings", None), "k_p", None)
    summary = {"stop_reasons": [o.reason for o in result.outcomes], "chatter": chatter_stats(cycles),
               "stages": stage_stats(cycles, k_p=k_p, tolerance_mm=protocols.stop.tolerance * 1e3),
               "paper": PAPER.get(config.experiment, {}), "diagonal_mm": diagonal}
    if config.experiment == "phantom":
        summary["penetrations"] = phantom_penetrations(cycles, protocols.phantom, reference.groups,
                                                       limits)
    paths["metrics"].write_text(json.dumps(metrics, indent=2) + "\n")
    paths["summary"].write_text(json.dumps(summary, indent=2) + "\n")
    figures = _figures(config, metrics, summary, cycles, reference, protocols)
    for name, fig in figures.items():
        path = out / "figures" / f"{name}.png"
        fig.savefig(path, dpi=110)
        paths[name] = path
    return ExperimentResult(config, metrics, summary, paths)


def _perturbations(source):
    """The perturbation profiles of ``source`` (a file or ``shipped``); bad input: ExperimentError."""
    from ..rig import RigError, load_perturbations
    try:
        return load_perturbations(source)
    except RigError as exc:
        raise ExperimentError(f"--perturbations: {exc}") from None


def _perturbation_record(rig) -> dict:
    """What config.yaml keeps of the perturbations: the settings and the twin's drawn spread."""
    record = {"settings": rig.perturbations.to_dict()}
    twin = getattr(rig.executor, "twin", None)          # the sim executor's twin (open rig)
    if twin is not None and rig.perturbations.spread.active:
        names = ("tendon.mu", "axial.tail_mu", "axial.roller_grip", "tendon.backlash")
        record["drawn"] = {name: {"base": float(twin.base_params.value(name)),
                                  "drawn": float(twin.params.value(name))} for name in names}
    return record


def _figures(config, metrics, summary, cycles, reference, protocols) -> dict:
    name = metrics["controller"]
    # the modes of the target that switched most: a chattering law is shown, not hidden
    figs = {"modes": fig_modes({name: cycles}, target=chattiest_target(cycles))}
    if config.experiment == "target":
        figs["converged"] = fig_converged(metrics, cycles)
        figs["positioning"] = fig_positioning({name: cycles}, target=0)
    elif config.experiment in ("square", "circle"):
        ref_mm = reference.points[:, :2] * 1e3
        curve = protocols.circle.curve_m() * 1e3 if config.experiment == "circle" else None
        figs["trajectory"] = fig_trajectory(metrics, cycles, ref_mm, curve)
    else:
        m = dict(metrics, _groups=reference.groups)
        figs["phantom"] = fig_phantom(m, cycles, protocols.phantom, summary["penetrations"])
    return figs
