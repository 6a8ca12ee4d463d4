"""The bench: settings, paired statistics, one table on the pool and on Dask, resuming."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mammobot_oc.cli import main
from mammobot_oc.experiments.bench import (SUMMARY_METRICS, TABLE_COLUMNS, TIMING_COLUMNS,
                                           BenchConfig, BenchError, bench_identity, bench_runs,
                                           load_bench_config, paired_differences, rig_seed,
                                           run_bench, run_status, summarize,
                                           summary_text, unconverged_reasons)

#: the t interval of a mean difference is exact arithmetic on the sample
STATS_RTOL = 1e-12


@pytest.fixture
def near_target(tmp_path):
    """One target a few cycles from the retracted start: a run of ~20-30 cycles."""
    path = tmp_path / "near.csv"
    path.write_text("x_mm,y_mm\n1.0,14.0\n")
    return str(path)


def test_shipped_bench_file_loads_and_overrides_apply():
    config = load_bench_config()
    assert config.controllers == ("switching", "mpc") and set(config.protocols) >= {"target"}
    # no perturbations unless asked for; "shipped" stays a name, a file becomes absolute
    assert config.perturbations is None
    assert load_bench_config(perturbations="shipped").perturbations == "shipped"
    assert Path(load_bench_config(perturbations="p.yaml").perturbations).is_absolute()
    small = load_bench_config(samples=4, seeds=[0, 1], controllers=["mpc", "switching"],
                              protocols=["square"], max_targets=2)
    assert (small.samples, small.seeds, small.controllers, small.protocols, small.max_targets) \
        == (4, (0, 1), ("mpc", "switching"), ("square",), 2)
    with pytest.raises(BenchError, match="unknown override 'sample'"):
        load_bench_config(sample=3)


def test_the_shipped_perturbed_bench_names_files_that_exist():
    from mammobot_oc import resources
    config = load_bench_config(resources.path("controllers/bench-perturbed.yaml"))
    assert list(config.controllers) == ["switching", "mpc"]
    assert list(config.protocols) == ["target", "square"] and config.samples == 20
    for name in ("targets", "protocols_file", "perturbations"):
        assert Path(getattr(config, name)).is_file(), name
    assert len(pd.read_csv(config.targets)) == 2
    assert len(bench_runs(config)) == 2 * 2 * 20


def test_a_bad_bench_key_is_one_line_naming_file_and_key(tmp_path, capsys):
    bad = tmp_path / "bench.yaml"
    bad.write_text("bench:\n  controllers: [switching]\n  samplez: 3\n")
    with pytest.raises(BenchError) as info:
        load_bench_config(bad)
    message = str(info.value)
    assert "\n" not in message and str(bad) in message and "'samplez'" in message
    assert main(["bench", "--config", str(bad), "--out", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "samplez" in err
    assert not (tmp_path / "out").exists()
    bad.write_text("bench:\n  protocols: [target, squares]\n")
    with pytest.raises(BenchError, match="unknown protocol 'squares'"):
        load_bench_config(bad)


def test_runs_are_ordered_and_paired_by_seed():
    config = BenchConfig(controllers=("switching", "mpc"), protocols=("target", "square"),
                         samples=3, first_sample=5, seeds=(0, 7))
    runs = bench_runs(config)
    assert len(runs) == 2 * 2 * 3 * 2 and [r.index for r in runs] == list(range(len(runs)))
    assert [(r.controller, r.protocol, r.sample, r.seed) for r in runs[:3]] == [
        ("switching", "target", 5, 0), ("switching", "target", 5, 7),
        ("switching", "target", 6, 0)]
    assert len({r.run_id for r in runs}) == len(runs)
    by_pair = {}
    for r in runs:
        by_pair.setdefault((r.sample, r.seed), set()).add(r.rig_seed)
    # one rig seed per (sample, seed), shared by every controller and protocol, all different
    assert all(len(s) == 1 for s in by_pair.values())
    assert len({next(iter(s)) for s in by_pair.values()}) == len(by_pair)
    assert rig_seed(0, 5) == runs[0].rig_seed and rig_seed(0, 5) != rig_seed(5, 0)


def _table(diffs, baseline=1.0):
    rows = []
    for k, d in enumerate(diffs):
        for controller, value in (("switching", baseline + 0.1 * k), ("mpc",
                                                                      baseline + 0.1 * k + d)):
            rows.append({"controller": controller, "protocol": "target", "sample": k,
                         "seed": 0, "status": "ok", "truth_mae_mm": value})
    return pd.DataFrame(rows)


def test_paired_differences_interval_and_win_rate():
    diffs = np.array([-0.3, -0.1, -0.2, 0.05, -0.25, 0.0])
    p = paired_differences(_table(diffs), "target", "switching", "mpc", "truth_mae_mm",
                           bootstrap=4000)
    assert p["n_pairs"] == len(diffs)
    np.testing.assert_allclose(p["mean"], diffs.mean(), rtol=STATS_RTOL)
    from scipy import stats
    half = stats.t.ppf(0.975, len(diffs) - 1) * diffs.std(ddof=1) / math.sqrt(len(diffs))
    np.testing.assert_allclose(p["t_ci"], [diffs.mean() - half, diffs.mean() + half],
                               rtol=STATS_RTOL)
    lo, hi = p["bootstrap_ci"]
    assert diffs.min() <= lo < diffs.mean() < hi <= diffs.max()
    assert (p["wins"], p["ties"], p["losses"]) == (4, 1, 1)
    np.testing.assert_allclose(p["win_rate"], 4.5 / 6, rtol=STATS_RTOL)
    # higher is better flips the wins; a missing partner drops the pair
    flipped = paired_differences(_table(diffs).iloc[:-1], "target", "switching", "mpc",
                                 "truth_mae_mm", lower_is_better=False)
    assert flipped["n_pairs"] == len(diffs) - 1 and flipped["wins"] == 1


def test_why_points_did_not_converge_is_counted_per_run_and_group():
    metrics = {"targets": [{"converged": False, "stop_reason": "saturated (insert)"},
                           {"converged": True, "stop_reason": "converged"},
                           {"converged": False, "stop_reason": "no progress"},
                           {"converged": False, "stop_reason": "saturated (insert)"},
                           {"converged": False}]}                  # written before the key
    assert unconverged_reasons(metrics) == "saturated (insert) x2; no progress x1; unknown x1"
    assert unconverged_reasons({"targets": [{"converged": True, "stop_reason": "x"}]}) is None
    table = _table(np.array([0.1, -0.1]))
    table["unconverged"] = ["saturated (insert) x2; no progress x1", "", "no progress x3", None]
    table["run_id"] = [f"run{k}" for k in range(len(table))]
    for metric in SUMMARY_METRICS:
        if metric not in table:
            table[metric] = 1.0
    config = load_bench_config(controllers=["switching", "mpc"], protocols=["target"], samples=2)
    summary = summarize(table, config, n_runs=4)
    groups = {g["controller"]: g["unconverged"] for g in summary["groups"]}
    assert groups == {"switching": {"no progress": 4, "saturated (insert)": 2}, "mpc": {}}
    assert "not converged, target switching: no progress 4, saturated (insert) 2" in \
        summary_text(summary)


def _fake_finished(task, *, metrics=None):
    from pathlib import Path
    run_dir = Path(task["dir"])
    run_dir.mkdir(parents=True)
    metrics = metrics or {"n_targets": 1, "n_converged": 1, "iterations": 3, "completion_s": 6.0,
                          "vision": {k: 0.1 for k in ("mae_mm", "mae_pct_arc", "sigma_mm",
                                                      "sigma_pct_arc", "norm_err_pct_diag",
                                                      "mean_sheath_catheter_mm")}}
    metrics.setdefault("truth", dict(metrics["vision"]))
    (run_dir / "metrics.json").write_text(json.dumps(metrics))
    (run_dir / "run.json").write_text(json.dumps({"status": "ok", "experiment": task["experiment"],
                                                  "metrics": metrics}))


def test_run_status_finished_only_when_complete(tmp_path):
    task = {"dir": str(tmp_path / "r"), "experiment": {"experiment": "target", "seed": 3}}
    assert run_status(task) is None
    _fake_finished(task)
    assert run_status(task) is not None
    # other settings (here the seed) than the run on disk: not this run
    assert run_status(dict(task, experiment={"experiment": "target", "seed": 4})) is None
    (tmp_path / "r" / "metrics.json").write_text('{"n_targets": 1, "n_conv')   # cut off
    assert run_status(task) is None
    (tmp_path / "r" / "run.json").unlink()
    assert run_status(task) is None


def test_restart_skips_finished_runs_and_redoes_partial_ones(tmp_path, near_target):
    out = tmp_path / "bench"
    config = load_bench_config(controllers=["switching"], protocols=["target"], samples=1,
                               targets=near_target, perturbations=None)
    first = run_bench(config, out=out, workers=1, progress=False)
    assert (first.ran, first.skipped) == (1, 0)
    done = out / "runs" / first.table["run_id"][0]
    (done / "kept.txt").write_text("a finished run is never touched again\n")
    stamp = (done / "metrics.json").stat().st_mtime_ns
    # the next sample's run was cut off: a folder with a partial log and no run.json
    bigger = load_bench_config(controllers=["switching"], protocols=["target"], samples=2,
                               targets=near_target, perturbations=None)
    partial = out / "runs" / bench_runs(bigger)[1].run_id
    partial.mkdir(parents=True)
    (partial / "cycles.csv").write_text("cycle,target\n0,0\n")
    report = run_bench(bigger, out=out, workers=1, progress=False, execute=False)
    assert (report.ran, report.skipped, len(report.table)) == (0, 1, 1)
    assert report.summary["n_runs"] == 2 and not (partial / "run.json").exists()
    lines = []
    second = run_bench(bigger, out=out, workers=1, progress=lines.append)
    assert (second.ran, second.skipped) == (1, 1)
    assert "1 finished before, 1 to run" in lines[0]
    assert (done / "kept.txt").exists() and (done / "metrics.json").stat().st_mtime_ns == stamp
    assert (partial / "run.json").exists() and len(pd.read_csv(partial / "cycles.csv")) > 1
    table = pd.read_csv(out / "bench.csv")
    assert list(table.columns) == list(TABLE_COLUMNS) and table["sample"].tolist() == [0, 1]
    assert (table["status"] == "ok").all() and (table["n_converged"] == 1).all()
    pd.testing.assert_frame_equal(table.iloc[:1].drop(columns=list(TIMING_COLUMNS)),
                                  first.table.drop(columns=list(TIMING_COLUMNS)),
                                  check_dtype=False)


def _pool_and_dask(tmp_path, config):
    pool = run_bench(config, out=tmp_path / "pool", workers=2, progress=False)
    dask = run_bench(config, out=tmp_path / "dask", workers=2, scheduler="local", progress=False)
    a, b = (pd.read_csv(tmp_path / name / "bench.csv") for name in ("pool", "dask"))
    assert len(a) == len(bench_runs(config)) and (a["status"] == "ok").all()
    # everything but the wall time is the same, row for row
    pd.testing.assert_frame_equal(a.drop(columns=list(TIMING_COLUMNS)),
                                  b.drop(columns=list(TIMING_COLUMNS)))
    assert bench_identity(a) == bench_identity(b) == pool.summary["identity"]["sha256"] \
        == dask.summary["identity"]["sha256"]
    # the runs ran in the workers, not in this process
    workers = {json.loads((tmp_path / "dask" / "runs" / r / "run.json").read_text())["worker"]
               for r in b["run_id"]}
    assert all(not w.endswith(f":{os.getpid()}") for w in workers)
    return a


def test_pool_and_dask_give_the_same_table_small(tmp_path, near_target):
    config = load_bench_config(protocols=["target"], samples=1, targets=near_target,
                               perturbations=None)
    table = _pool_and_dask(tmp_path, config)
    assert table["controller"].tolist() == ["switching", "mpc"]


@pytest.mark.slow
def test_pool_and_dask_give_the_same_table(tmp_path):
    # the bench: 2 controllers x 1 protocol x 4 samples (first grid target of each)
    # with the shipped perturbations on: stalls, set-back, noise and dropouts are drawn from the
    # rig seed alone, so the workers agree
    config = load_bench_config(protocols=["target"], samples=4, max_targets=1,
                               perturbations="shipped")
    table = _pool_and_dask(tmp_path, config)
    assert len(table) == 8 and table["sample"].tolist() == [0, 1, 2, 3] * 2
    summary = json.loads((tmp_path / "dask" / "summary.json").read_text())
    assert {p["metric"] for p in summary["paired"]} >= {"truth_mae_mm", "cycles"}
    assert all(p["n_pairs"] == 4 for p in summary["paired"])
