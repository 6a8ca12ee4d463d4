"""``report.md`` and ``report.html`` of a reproduction run, from the run's own files only.

Every number in the report is read from a file of the run: ``identification/table2.csv``,
``fits.json`` and ``params.yaml`` (Table II, the parameters, Table I as the fit saw it),
``<experiment>/<controller>/metrics.json`` and ``summary.json`` (Tables III-IV, the phantom,
the paper's figures the experiment compared with, the chatter counts), ``protocols.yaml`` (the
stop rule's tolerance), ``errata/errata.json`` and ``bench/bench.csv`` / ``summary.json``. The
plain-words readings are templates filled with those numbers. Nothing is typed in.

The comparison figures across controllers (Fig. 6) are drawn here from the runs' ``cycles.csv``
into ``figures/``.
"""

from __future__ import annotations

import datetime
import json
import math
from pathlib import Path
from typing import Any

import pandas as pd
import yaml

from .render import Bullets, Code, Figure, Heading, Para, Table, to_html, to_markdown

__all__ = ["write_report", "build_report", "TABLE3_COLUMNS", "TABLE4_COLUMNS", "fmt"]

#: Table III's columns after "run" and "frame": (header, metrics key, decimals)
TABLE3_COLUMNS = (("MAE [mm]", "mae_mm", 3), ("MAE [% arc]", "mae_pct_arc", 2),
                  ("sigma [mm]", "sigma_mm", 3), ("sigma [% arc]", "sigma_pct_arc", 2),
                  ("norm. error [% diag]", "norm_err_pct_diag", 2))
#: Table IV's columns after "run" and "frame"
TABLE4_COLUMNS = TABLE3_COLUMNS + (("sheath-catheter [mm]", "mean_sheath_catheter_mm", 2),)

FRAMES = (("vision", "vision frame"), ("truth", "ground truth"))


def fmt(value, digits: int = 3) -> str:
    """A number as the report prints it (``n/a`` for a missing or non-finite one)."""
    if value is None:
        return "n/a"
    try:
        value = float(value)
    except (TypeError, ValueError):
        return str(value)
    if not math.isfinite(value):
        return "n/a"
    return f"{value:.{digits}f}"


def _sci(value, digits: int = 4) -> str:
    if value is None or not math.isfinite(float(value)):
        return "n/a"
    return f"{float(value):.{digits}g}"


def _read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _ratio_words(ours: float | None, paper: float | None, unit: str, digits: int = 3) -> str:
    if ours is None or paper is None or not math.isfinite(ours) or not paper:
        return f"ours {fmt(ours, digits)} {unit}, the paper's {fmt(paper, digits)} {unit}"
    ratio = ours / paper
    if 0.8 <= ratio <= 1.25:
        how = "close to"
    elif ratio < 1:
        how = f"{fmt(1 / ratio, 1)} times smaller than"
    else:
        how = f"{fmt(ratio, 1)} times larger than"
    return (f"ours {fmt(ours, digits)} {unit} is {how} the paper's {fmt(paper, digits)} {unit}")


# ----------------------------------------------------------------------------- loading
class _Run:
    """The files of one run folder, read once."""

    def __init__(self, out: Path, info: dict):
        self.out = out
        self.info = info
        ident = out / "identification"
        self.table2 = pd.read_csv(ident / "table2.csv") if (ident / "table2.csv").exists() else None
        self.fits = _read_json(ident / "fits.json") or []
        params = ident / "params.yaml"
        self.params = yaml.safe_load(params.read_text()) if params.exists() else {}
        self.errata = _read_json(out / "errata" / "errata.json") or []
        self.tolerance_mm = self.dwell = None
        if (out / "protocols.yaml").exists():
            from ..protocols import load_protocols
            stop = load_protocols(out / "protocols.yaml").stop
            self.tolerance_mm, self.dwell = stop.tolerance * 1e3, stop.dwell
        self.experiments: dict[str, dict[str, dict]] = {}
        for kind in ("target", "square", "circle", "phantom"):
            runs = {}
            for folder in sorted((out / kind).glob("*")) if (out / kind).is_dir() else []:
                metrics = _read_json(folder / "metrics.json")
                if metrics is None or not (folder / "step.json").exists():
                    continue
                runs[folder.name] = {"metrics": metrics, "folder": folder,
                                     "summary": _read_json(folder / "summary.json") or {}}
            self.experiments[kind] = runs

    def ordered(self, kind: str, names) -> list[tuple[str, dict]]:
        runs = self.experiments.get(kind, {})
        order = [n for n in names if n in runs] + sorted(n for n in runs if n not in names)
        return [(n, runs[n]) for n in order]


# ----------------------------------------------------------------------------- sections
def _header(run: _Run) -> list:
    info = run.info
    steps = info.get("steps", [])
    blocks = [Heading(1, "MAMMOBOT's study reproduced on the simulated rig"),
              Para(f"Written by `mammobot-oc reproduce` on "
                   f"{datetime.datetime.now(datetime.timezone.utc).strftime('%Y-%m-%d %H:%M UTC')}"
                   f": settings `{info.get('section')}`, rig `{info.get('rig')}`, seed "
                   f"{info.get('seed')}, {info.get('workers')} worker process(es); this "
                   f"invocation took {fmt(info.get('wall_s'), 1)} s of wall time (steps already "
                   f"complete were skipped)."),
              Para("How to read it: the paper's rows are its real-rig figures (measured in its "
                   "registered vision frame); ours are on the digital twin, in the vision frame "
                   "the controller used and in the twin's ground truth. Every number below is "
                   "read from the run's own files, named under each table; the readings are "
                   "templates filled with those numbers.")]
    if steps:
        blocks.append(Table(["step", "status", "wall [s]", "note"],
                            [[s["name"], s["status"], fmt(s["wall_s"], 1), s.get("message", "")]
                             for s in steps], ["l", "l", "r", "l"]))
    return blocks


def _table2(run: _Run) -> list:
    blocks = [Heading(2, "Table II: curvature error of each model")]
    if run.table2 is None:
        return blocks + [Para("The identification step did not finish: no `table2.csv`.")]
    t = run.table2
    extra = {f.get("label"): f.get("extra") for f in run.fits}
    rows = []
    for r in t.itertuples():
        paper = getattr(r, "paper_mae_per_m")
        rows.append([r.model, fmt(paper, 2), fmt(r.mae_per_m, 2), fmt(r.rmse_per_m, 2),
                     fmt(r.cv_mae_per_m, 2), fmt(r.max_abs_per_m, 2),
                     "yes" if str(r.identifiable) == "True" else "no",
                     "not in the paper" if str(r.from_paper) != "True" else
                     "extra: " + extra[r.model] if extra.get(r.model) else "paper"])
    blocks.append(Table(["model", "paper MAE [1/m]", "MAE [1/m]", "RMSE [1/m]",
                         "CV MAE [1/m]", "max abs [1/m]", "identifiable", "from"], rows,
                        ["l", "r", "r", "r", "r", "r", "l", "l"]))
    dataset = run.params.get("dataset", "the shipped dataset")
    blocks.append(Para(f"From `identification/table2.csv` ({run.params.get('n', 'n/a')} points "
                       f"of `{Path(str(dataset)).name}`, the twin's curvature sweep). CV MAE: "
                       f"{_cv_folds(run)}-fold cross-validated."))
    readings = []
    for r in t.itertuples():
        paper = r.paper_mae_per_m
        if not (isinstance(paper, float) and math.isfinite(paper)):
            continue
        why = ("no free parameter, so the error is the model's geometry against the data"
               if r.model in ("K1", "K2") else
               "fitted; the floor is set by what the twin does and the model does not "
               "(friction, backlash, the sheath), not by the paper's rig")
        readings.append(f"**{r.model}**: {_ratio_words(r.mae_per_m, paper, '1/m', 2)}; {why}.")
    kin = t[t["model"].isin(["K1", "K2"])]["mae_per_m"]
    mech = t[t["model"].isin(["M1", "M2", "M3"])]["mae_per_m"]
    if len(kin) and len(mech):
        ratio = kin.min() / mech.max() if mech.max() else math.inf
        readings.append(f"The paper's ordering (kinematics far worse than mechanics) "
                        f"{'holds' if ratio > 2 else 'does not hold'} here: the best kinematics "
                        f"MAE is {fmt(ratio, 1)} times the worst mechanics MAE.")
    m2, m3 = t[t["model"] == "M2"], t[t["model"] == "M3"]
    if len(m2) and len(m3):
        readings.append(f"M3 against M2: {fmt(m3['mae_per_m'].iloc[0], 2)} against "
                        f"{fmt(m2['mae_per_m'].iloc[0], 2)} 1/m: as in the paper, the "
                        f"misalignment term makes little difference.")
    blocks.append(Bullets(readings))
    blocks += _parameters(run)
    blocks.append(Figure("identification/fig5.png",
                         "Fig. 5: curvature of each model against the data over lengths and "
                         "tendon displacements (identification/fig5.png)"))
    return blocks


def _cv_folds(run: _Run) -> str:
    for f in run.fits:
        folds = f.get("errors_per_m", {}).get("cv_folds")
        if folds:
            return str(folds)
    return "k"


def _parameters(run: _Run) -> list:
    blocks = [Heading(3, "Identified parameters, with uncertainty")]
    table1 = {(r["model"], r["parameter"]): r for r in run.params.get("table1_vs_fit", [])}
    rows = []
    for f in run.fits:
        for name, p in f.get("parameters", {}).items():
            lo, hi = (p.get("ci95") or [None, None])[:2]
            t1 = table1.get((f["label"], name), {}).get("table1")
            rel = (100 * p["stderr"] / abs(p["value"])
                   if p.get("stderr") is not None and p.get("value") else None)
            rows.append([f["label"], name, _sci(p["value"]), _sci(p.get("stderr"), 3),
                         fmt(rel, 1), f"[{_sci(lo, 3)}, {_sci(hi, 3)}]", p.get("unit", ""),
                         _sci(t1) if t1 is not None else "-"])
    if not rows:
        return blocks + [Para("No fitted parameters (no `fits.json`).")]
    blocks.append(Table(["model", "parameter", "value", "std. error", "std. error [%]",
                         "95 % interval", "unit", "Table I"], rows,
                        ["l", "l", "r", "r", "r", "r", "l", "r"]))
    blocks.append(Para("From `identification/fits.json` (values, standard errors, intervals) "
                       "and `params.yaml` (Table I as printed). The verdicts of the fit:"))
    verdicts = [f"**{f['label']}**: " + "; ".join(f.get("verdict", []))
                for f in run.fits if f.get("parameters")]
    blocks.append(Bullets(verdicts))
    note = run.params.get("table1_note")
    if note:
        blocks.append(Para(f"Table I against the fit: {note}"))
    return blocks


def _frame_rows(name: str, m: dict, keys, with_counts: bool) -> list[list[str]]:
    rows = []
    for frame, label in FRAMES:
        row = [name, label]
        if with_counts:
            row.append(f"{m['n_converged']}/{m['n_targets']}")
        row += [fmt(m[frame].get(key), d) for _, key, d in keys]
        row += [str(m["iterations"]), fmt(m["completion_s"], 1)]
        rows.append(row)
    return rows


def _paper_row(paper: dict, keys, with_counts: bool) -> list[str]:
    row = ["paper", "vision frame"] + (["-"] if with_counts else [])
    row += [fmt(paper.get(key), d) if key in paper else "-" for _, key, d in keys]
    row += [str(paper["iterations"]) if "iterations" in paper else "-",
            fmt(paper["completion_s"], 1) if "completion_s" in paper else "-"]
    return row


def _tolerance_words(run: _Run) -> str:
    if run.tolerance_mm is None:
        return ""
    return (f"a step ends converged when the vision-frame error is below "
            f"{fmt(run.tolerance_mm, 2)} mm for {run.dwell} observations (`protocols.yaml`, "
            f"`stop`); the paper does not state its criterion")


def _table3(run: _Run) -> list:
    from .config import FIG6_CONTROLLERS
    runs = run.ordered("target", FIG6_CONTROLLERS)
    blocks = [Heading(2, "Table III: target positioning (Figs. 6-7)")]
    if not runs:
        return blocks + [Para("No target-positioning run finished.")]
    paper = runs[0][1]["summary"].get("paper", {})
    rows = [_paper_row(paper, TABLE3_COLUMNS, True)]
    for name, r in runs:
        rows += _frame_rows(name, r["metrics"], TABLE3_COLUMNS, True)
    header = (["run", "frame", "converged"] + [h for h, _, _ in TABLE3_COLUMNS]
              + ["cycles", "rig time [s]"])
    blocks.append(Table(header, rows, ["l", "l"] + ["r"] * (len(header) - 2)))
    m0 = runs[0][1]["metrics"]
    targets = ", ".join(f"({fmt(t['x_mm'], 1)}, {fmt(t['y_mm'], 1)})" for t in m0["targets"])
    diag = runs[0][1]["summary"].get("diagonal_mm")
    blocks.append(Para(f"From `target/<controller>/metrics.json` (the paper's row: their "
                       f"`summary.json`). {m0['n_targets']} target(s) per controller at (x, y) mm "
                       f"= {targets}, each from the retracted robot; normalised by the grid's "
                       f"diagonal {fmt(diag, 1)} mm; cycles and rig time summed over the "
                       f"targets. {_tolerance_words(run).capitalize()}."))
    readings = []
    for name, r in runs:
        readings.append(_reading_target(run, name, r, paper))
    blocks.append(Bullets(readings))
    figure = run.out / "figures" / "fig6_target0.png"
    if figure.exists():
        blocks.append(Figure("figures/fig6_target0.png",
                             "Fig. 6: tip (ground truth) and distance to the first target "
                             "against duty cycles, every controller (figures/fig6_target0.png, "
                             "from the runs' cycles.csv)"))
    chatter = run.out / "figures" / "chatter_target0.png"
    if chatter.exists():
        blocks.append(Figure("figures/chatter_target0.png",
                             "Modes and tendon commands on the first target: the printed "
                             "switching law against the latched one (figures/chatter_target0.png)"))
    for name in ("switching", "mpc"):
        if name in run.experiments["target"]:
            blocks.append(Figure(f"target/{name}/figures/converged.png",
                                 f"Fig. 7 ({name}): converged positions against the targets "
                                 f"(target/{name}/figures/converged.png)"))
    return blocks


def _agreement(m: dict, key: str = "mae_mm") -> str:
    v, t = m["vision"].get(key), m["truth"].get(key)
    if v is None or t is None:
        return ""
    if abs(v - t) < 5e-4:
        return ("the vision frame and the ground truth agree (this rig's observer reads the "
                "twin's tips)")
    return (f"the ground truth differs from the vision frame by {fmt(t - v, 3)} mm "
            f"(triangulation and registration error of the rendered vision)")


def _reading_target(run: _Run, name: str, r: dict, paper: dict) -> str:
    m, s = r["metrics"], r["summary"]
    parts = [f"**{name}**: {m['n_converged']}/{m['n_targets']} converged; truth MAE: "
             f"{_ratio_words(m['truth'].get('mae_mm'), paper.get('mae_mm'), 'mm')}"]
    agree = _agreement(m)
    if agree:
        parts.append(agree)
    reasons = s.get("stop_reasons", [])
    if name.startswith("open-loop"):
        parts.append(f"an open-loop controller stops where its model puts the tip "
                     f"({reasons.count('settled')} of {len(reasons)} settled): what is left is "
                     f"the model's error at these targets, which no feedback removes")
    elif m["n_converged"] == m["n_targets"] and run.tolerance_mm is not None:
        vision = m["vision"].get("mae_mm")
        if vision is not None and vision <= run.tolerance_mm:
            parts.append(f"every target converged, so each vision-frame error is below the "
                         f"{fmt(run.tolerance_mm, 2)} mm tolerance by construction (vision-frame "
                         f"MAE {_ratio_words(vision, paper.get('mae_mm'), 'mm')}, the paper's "
                         f"also in its vision frame): our figure is set by our stopping rule, and "
                         f"the paper's rule is not printed")
    elif m["n_converged"] < m["n_targets"]:
        others = sorted(set(x for x in reasons if x != "converged"))
        parts.append(f"the others stopped on: {', '.join(others)}")
    ch = s.get("chatter", {})
    if ch and name.startswith("switching"):
        parts.append(f"{ch.get('deflect_proportional_flips')} deflect-proportional flips and "
                     f"{ch.get('tendon_reversals')} tendon reversals in {m['iterations']} cycles")
    return "; ".join(parts) + "."


def _table4(run: _Run) -> list:
    from .config import FIG6_CONTROLLERS
    blocks = [Heading(2, "Table IV: square and circle trajectories (Fig. 8)")]
    any_run = False
    for kind in ("square", "circle"):
        runs = run.ordered(kind, FIG6_CONTROLLERS)
        if not runs:
            continue
        any_run = True
        paper = runs[0][1]["summary"].get("paper", {})
        rows = [_paper_row(paper, TABLE4_COLUMNS, False)]
        for name, r in runs:
            rows += _frame_rows(name, r["metrics"], TABLE4_COLUMNS, False)
        header = (["run", "frame"] + [h for h, _, _ in TABLE4_COLUMNS]
                  + ["iterations", "time [s]"])
        blocks.append(Heading(3, f"{kind.capitalize()}"))
        blocks.append(Table(header, rows, ["l", "l"] + ["r"] * (len(header) - 2)))
        m0 = runs[0][1]["metrics"]
        blocks.append(Para(f"From `{kind}/<controller>/metrics.json` (the paper's row: their "
                           f"`summary.json`). {m0['n_targets']} reference steps followed one "
                           f"after the other; errors at the end of each step; normalised by "
                           f"{fmt(runs[0][1]['summary'].get('diagonal_mm'), 1)} mm; time on the "
                           f"rig clock."))
        readings = [_reading_trajectory(run, kind, name, r, paper) for name, r in runs]
        blocks.append(Bullets(readings))
        for name, _ in runs:
            if name in ("switching", "mpc"):
                blocks.append(Figure(f"{kind}/{name}/figures/trajectory.png",
                                     f"Fig. 8 ({kind}, {name}): the tip's path against the "
                                     f"reference ({kind}/{name}/figures/trajectory.png)"))
    if not any_run:
        blocks.append(Para("No trajectory run finished."))
    return blocks


def _reading_trajectory(run: _Run, kind: str, name: str, r: dict, paper: dict) -> str:
    m = r["metrics"]
    parts = [f"**{name}**: {m['n_converged']}/{m['n_targets']} steps converged; truth MAE: "
             f"{_ratio_words(m['truth'].get('mae_mm'), paper.get('mae_mm'), 'mm')}"]
    agree = _agreement(m)
    if agree:
        parts.append(agree)
    if "iterations" in paper:
        words = _ratio_words(float(m["iterations"]), float(paper["iterations"]), "cycles", 0)
        parts.append(f"iterations: {words}")
        if m["iterations"] > 1.25 * paper["iterations"] and run.tolerance_mm is not None:
            parts.append(f"each of our {m['n_targets']} steps ends only when the tip is "
                         f"within {fmt(run.tolerance_mm, 2)} mm, so the count grows with the "
                         f"number of steps and the tolerance, which the paper does not give")
    sc, psc = m["truth"].get("mean_sheath_catheter_mm"), paper.get("mean_sheath_catheter_mm")
    if psc is not None:
        parts.append(f"sheath-catheter distance: {_ratio_words(sc, psc, 'mm', 2)}")
    return "; ".join(parts) + "."


def _phantom(run: _Run) -> list:
    from .config import FIG6_CONTROLLERS
    runs = run.ordered("phantom", FIG6_CONTROLLERS)
    blocks = [Heading(2, "Fig. 10: the duct phantom")]
    if not runs:
        return blocks + [Para("No phantom run finished.")]
    paper = runs[0][1]["summary"].get("paper", {})
    rows = [["paper", "all", "-", "-", "-", "-", fmt(paper.get("completion_s"), 1),
             fmt(paper.get("mean_sheath_catheter_mm"), 2)]]
    readings = []
    for name, r in runs:
        m, pen = r["metrics"], r["summary"].get("penetrations", {})
        total = pen.get("total", {})
        for label, p in pen.items():
            if label == "total":
                continue
            reached = ("yes" if p["reached"] else "no") if "reached" in p else "-"
            rows.append([name, label, reached, str(p.get("count")), fmt(p.get("max_depth_mm"), 2),
                         str(p.get("cycles")), fmt(p.get("time_s"), 1), "-"])
        rows.append([name, "all", ", ".join(total.get("reached", [])) or "none",
                     str(total.get("count")), fmt(total.get("max_depth_mm"), 2),
                     str(m["iterations"]), fmt(m["completion_s"], 1),
                     fmt(m["truth"].get("mean_sheath_catheter_mm"), 2)])
        branches = [k for k, p in pen.items() if k != "total" and "reached" in p]
        text = (f"**{name}**: reached {len(total.get('reached', []))} of {len(branches)} "
                f"branches with {total.get('count')} wall penetration(s) (deepest "
                f"{fmt(total.get('max_depth_mm'), 2)} mm); time: "
                f"{_ratio_words(m['completion_s'], paper.get('completion_s'), 's', 1)}")
        if "bound_s" in total:
            text += (f"; at the full insertion per cycle the reference's arc-length changes "
                     f"alone need {total['bound_cycles']} cycles ({fmt(total['bound_s'], 1)} s "
                     f"on the rig clock)")
        text += ("; our duct is a 2-D channel of our own (the paper does not give its "
                 "phantom's geometry) without contact forces, so the times compare loosely.")
        readings.append(text)
    blocks.append(Table(["run", "part", "reached", "wall penetrations", "max depth [mm]",
                         "cycles", "time [s]", "sheath-catheter [mm]"], rows,
                        ["l", "l", "l", "r", "r", "r", "r", "r"]))
    blocks.append(Para("From `phantom/<controller>/metrics.json` and `summary.json` "
                       "(penetrations: entries of the catheter tip's body, ground truth, past "
                       "the duct wall; time on the rig clock). The paper's row is its autonomous "
                       "run."))
    blocks.append(Bullets(readings))
    for name, _ in runs:
        blocks.append(Figure(f"phantom/{name}/figures/phantom.png",
                             f"Fig. 10 ({name}): the catheter tip in the duct "
                             f"(phantom/{name}/figures/phantom.png)"))
    return blocks


#: bench.csv columns the report shows per (protocol, controller): (header, column, statistic, digits)
BENCH_COLUMNS = (("converged [%]", "converged_frac", "mean100", 1),
                 ("truth MAE [mm] median", "truth_mae_mm", "median", 3),
                 ("truth MAE [mm] max", "truth_mae_mm", "max", 3),
                 ("cycles median", "cycles", "median", 0),
                 ("MPC fallbacks", "fallbacks", "sum", 0))


def _statistic(values: pd.Series, how: str) -> float | None:
    values = pd.to_numeric(values, errors="coerce").dropna()
    if not len(values):
        return None
    if how == "mean100":
        return 100 * float(values.mean())
    return float(getattr(values, how)())


def _bench(run: _Run) -> list:
    blocks = [Heading(2, "Bench: MPC against the switching controller")]
    folder = run.out / "bench"
    note = run.info.get("bench_note")
    if not (folder / "bench.csv").exists() or not (folder / "step.json").exists():
        text = note or "The bench did not run (`--no-bench` or the settings' `bench: false`)."
        return blocks + [Para(text)]
    table = pd.read_csv(folder / "bench.csv")
    ok = table[table["status"] == "ok"] if "status" in table else table
    rows = []
    for (protocol, controller), part in ok.groupby(["protocol", "controller"], sort=False):
        samples = part["sample"].nunique() if "sample" in part else len(part)
        rows.append([protocol, controller, str(len(part)), str(samples)]
                    + [fmt(_statistic(part[col], how), d) if col in part else "n/a"
                       for _, col, how, d in BENCH_COLUMNS])
    blocks.append(Table(["protocol", "controller", "runs", "twin samples"]
                        + [h for h, _, _, _ in BENCH_COLUMNS], rows,
                        ["l", "l"] + ["r"] * (2 + len(BENCH_COLUMNS))))
    failed = len(table) - len(ok)
    blocks.append(Para(f"From `bench/bench.csv` ({len(table)} runs, {failed} failed; each run one "
                       f"experiment folder in `bench/runs/`, on a twin drawn by "
                       f"`sample_twin_params`)."))
    summary = _read_json(folder / "summary.json") or {}
    paired = summary.get("paired") or []
    if paired:
        prow = []
        for p in paired:
            t = p.get("t_ci") or [None, None]
            b = p.get("bootstrap_ci") or [None, None]
            prow.append([p["protocol"], p["difference"], p["metric"], str(p["n_pairs"]),
                         fmt(p.get("mean"), 3), f"[{fmt(t[0], 3)}, {fmt(t[1], 3)}]",
                         f"[{fmt(b[0], 3)}, {fmt(b[1], 3)}]", fmt(p.get("win_rate"), 2)])
        level = fmt(100 * paired[0].get("confidence", 0.95), 0)
        blocks.append(Table(["protocol", "difference", "metric", "pairs", "mean",
                             f"t {level} % interval", f"bootstrap {level} % interval",
                             "win rate"], prow, ["l", "l", "l", "r", "r", "r", "r", "r"]))
        blocks.append(Para("Paired differences over the same twin samples and seeds, from "
                           "`bench/summary.json` (computed by the bench from `bench.csv`). With "
                           "this few pairs an interval is wide or missing: the full bench is "
                           "`mammobot-oc bench` (controllers/README.md)."))
    for png in sorted((folder / "figures").glob("*.png")):
        rel = png.relative_to(run.out).as_posix()
        blocks.append(Figure(rel, f"bench: {png.stem} ({rel})"))
    return blocks


def _errata(run: _Run) -> list:
    blocks = [Heading(2, "The print's inconsistencies and what the toolbox does")]
    if not run.errata:
        return blocks + [Para("The errata step did not finish: no `errata/errata.json`.")]
    rows = []
    for e in run.errata:
        rows.append([str(e["number"]), e.get("title", ""), e.get("status", ""), _measured(e, run),
                     e.get("action", "")])
    blocks.append(Table(["#", "the print", "this run", "numbers of this run",
                         "what the toolbox does"], rows, ["r", "l", "l", "l", "l"]))
    blocks.append(Para("From `errata/errata.json` (computed in this run with the library's own "
                       "functions on Table I and on the identified values) and, for 10, the "
                       "target runs' `summary.json`. Numbering: errata 1-7 are those of "
                       "`docs/models.md` (and of the toolbox's warnings); 8-9 are the paper's "
                       "other slips, 10 the open point of eq. (19)."))
    return blocks


def _measured(entry: dict, run: _Run) -> str:
    m = entry.get("measured", {})
    n = entry["number"]
    if n == 1:
        return (f"round trip (13)->(14): printed off by {fmt(m.get('round_trip_printed_pct'), 1)} "
                f"%, corrected by {_sci(m.get('round_trip_corrected_pct'), 2)} %, the toolbox's "
                f"M1 by {_sci(m.get('round_trip_toolbox_pct'), 2)} % ({m.get('source')})")
    if n == 2:
        return (f"radius right ({_sci(m.get('radius_error_pct'), 2)} % off), length "
                f"{fmt(m.get('length_error_printed_pct'), 1)} % off as printed, "
                f"{_sci(m.get('length_error_toolbox_pct'), 2)} % in the toolbox ({m.get('source')})")
    if n == 3:
        return (f"Table I {fmt(m.get('r_o_table1_mm'), 3)} mm against eq. (3) "
                f"{fmt(m.get('r_o_eq3_mm'), 3)} mm")
    if n == 4:
        return f"r_i = {fmt(m.get('r_i_mm'), 3)} mm < r_t = {fmt(m.get('r_t_mm'), 3)} mm"
    if n == 5:
        return (f"eq. (15) with Table I moves at most {_sci(m.get('eq15_max_slope_per_m_per_mm'), 3)}"
                f" 1/m per mm of pull (20-100 mm, 4-34 kPa); lever estimate "
                f"{_sci(m.get('table1_authority_per_m_per_mm'), 3)} 1/m per mm")
    if n == 6:
        return (f"d kappa / d r_o = {_sci(m.get('dkappa_dr_o'), 3)}, d kappa / d r_c = "
                f"{_sci(m.get('dkappa_dr_c'), 3)} (1/m per m)")
    if n == 7:
        return (f"curvature at zero pull {fmt(m.get('kappa_zero_pull_4kPa_per_m'), 3)} 1/m at "
                f"4 kPa, {fmt(m.get('kappa_zero_pull_34kPa_per_m'), 3)} 1/m at 34 kPa "
                f"({m.get('source')})")
    if n == 8:
        square = run.experiments.get("square", {})
        paper = next(iter(square.values()))["summary"].get("paper", {}) if square else {}
        if paper:
            return (f"the paper's square row used here: sigma {fmt(paper.get('sigma_mm'), 2)} mm "
                    f"({fmt(paper.get('sigma_pct_arc'), 2)} % arc)")
        return "-"
    if n == 10:
        parts = []
        for name in ("switching-paper", "switching"):
            r = run.experiments.get("target", {}).get(name)
            if r:
                ch = r["summary"].get("chatter", {})
                parts.append(f"`{name}`: {ch.get('deflect_proportional_flips')} "
                             f"deflect-proportional flips, {ch.get('tendon_reversals')} tendon "
                             f"reversals in {r['metrics']['iterations']} cycles, "
                             f"{r['metrics']['n_converged']}/{r['metrics']['n_targets']} "
                             f"converged")
        return "; ".join(parts) or "-"
    return "-"


def _files(run: _Run) -> list:
    return [Heading(2, "Files of this run"),
            Code("\n".join(["identification/   table2.csv params.yaml fits.json residuals.csv "
                            "fig5.png",
                            "errata/           errata.json",
                            "target|square|circle|phantom/<controller>/   metrics.json "
                            "cycles.csv config.yaml summary.json figures/ executor.log",
                            "bench/            bench.csv summary.json figures/ runs/",
                            "protocols.yaml    the placement and stop rules every experiment ran "
                            "with",
                            "*/step.json       per step: its settings and each output's size "
                            "and SHA-256 (a re-run skips a step whose step.json matches)",
                            "figures/          comparison figures drawn by the report",
                            "report.md, report.html"]))]


def _comparison_figures(run: _Run) -> None:
    from ..figures import fig_modes, fig_positioning
    from .config import FIG6_CONTROLLERS
    runs = run.ordered("target", FIG6_CONTROLLERS)
    if not runs:
        return
    figures = run.out / "figures"
    figures.mkdir(exist_ok=True)
    cycles = {n: pd.read_csv(r["folder"] / "cycles.csv") for n, r in runs}
    fig_positioning(cycles, target=0).savefig(figures / "fig6_target0.png", dpi=90)
    chatter = {n: c for n, c in cycles.items() if n in ("switching", "switching-paper")}
    if len(chatter) == 2:
        fig_modes(chatter, target=0).savefig(figures / "chatter_target0.png", dpi=90)


def build_report(out: str | Path, info: dict) -> list:
    """The report's blocks for the run folder ``out`` (``info``: the run's settings and steps)."""
    run = _Run(Path(out), info)
    _comparison_figures(run)
    return (_header(run) + _table2(run) + _table3(run) + _table4(run) + _phantom(run)
            + _bench(run) + _errata(run) + _files(run))


def write_report(out: str | Path, info: dict) -> dict[str, Path]:
    """Write ``report.md`` and ``report.html`` (figures embedded) into ``out``."""
    out = Path(out)
    blocks = build_report(out, info)
    paths = {"report_md": out / "report.md", "report_html": out / "report.html"}
    paths["report_md"].write_text(to_markdown(blocks))
    paths["report_html"].write_text(to_html(blocks, out, "MAMMOBOT reproduced"))
    (out / "run.json").write_text(json.dumps(info, indent=1, default=str) + "\n")
    paths["run"] = out / "run.json"
    return paths
