"""``mammobot-oc reproduce``: settings, resumable steps, the report's numbers against the run's files.

The default run has one small end-to-end check (one target, two controllers, no trajectories, no
bench: a few seconds of rig time); ``reproduce --quick`` itself is the slow test. Both parse the
numbers of ``report.md``'s tables and compare them with ``metrics.json`` and ``table2.csv``.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mammobot_oc.cli import main
from mammobot_oc.experiments.reproduce import (ReproduceConfig, ReproduceError, Step, is_complete,
                                               load_reproduce_config)
from mammobot_oc.experiments.reproduce.render import (Bullets, Figure, Heading, Para, Table,
                                                      to_html, to_markdown)
from mammobot_oc.experiments.reproduce.report import TABLE3_COLUMNS, TABLE4_COLUMNS
from mammobot_oc.experiments.reproduce.steps import write_manifest
from mammobot_oc.params import ParamError

FRAMES = {"vision frame": "vision", "ground truth": "truth"}


# ----------------------------------------------------------------------------- helpers
def _tables(markdown: str) -> dict[str, list[list[str]]]:
    """Every table of a Markdown text under the heading above it: rows of cells (header first)."""
    tables: dict[str, list[list[str]]] = {}
    heading, rows = None, None
    for line in markdown.splitlines() + [""]:
        if line.startswith("#"):
            heading = line.lstrip("#").strip()
        if line.startswith("|"):
            cells = [c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]
            if rows is None:
                rows = []
            if not all(re.fullmatch(r":?-+:?", c) for c in cells):
                rows.append(cells)
        elif rows is not None:
            tables.setdefault(heading, rows)
            rows = None
    return tables


def _close(shown: str, value, digits: int, where: str) -> None:
    """A number printed with ``digits`` decimals equals the file's value to half a last digit."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        assert shown == "n/a", where
        return
    np.testing.assert_allclose(float(shown), float(value), atol=0.5 * 10 ** -digits + 1e-12,
                               rtol=0, err_msg=where)


def _check_report_against_files(out: Path) -> dict:
    """Compare Tables II, III (and IV where present) of report.md with the run's own files."""
    text = (out / "report.md").read_text()
    tables = _tables(text)
    # Table II against table2.csv
    t2 = next(rows for title, rows in tables.items() if title.startswith("Table II"))
    frame = pd.read_csv(out / "identification" / "table2.csv").set_index("model")
    header = t2[0]
    assert header[:3] == ["model", "paper MAE [1/m]", "MAE [1/m]"]
    assert [r[0] for r in t2[1:]] == list(frame.index)
    for row in t2[1:]:
        model = row[0]
        _close(row[1], frame.loc[model, "paper_mae_per_m"], 2, f"Table II paper {model}")
        _close(row[2], frame.loc[model, "mae_per_m"], 2, f"Table II MAE {model}")
        _close(row[3], frame.loc[model, "rmse_per_m"], 2, f"Table II RMSE {model}")
        _close(row[4], frame.loc[model, "cv_mae_per_m"], 2, f"Table II CV MAE {model}")
    checked = {"table2": len(t2) - 1}
    # Table III and IV against each run's metrics.json, the paper's row against summary.json
    for title, kind, columns, first in (("Table III", "target", TABLE3_COLUMNS, 3),
                                        ("Square", "square", TABLE4_COLUMNS, 2),
                                        ("Circle", "circle", TABLE4_COLUMNS, 2)):
        rows = next((r for t, r in tables.items() if t.startswith(title)), None)
        runs = sorted(p.name for p in (out / kind).glob("*") if (p / "step.json").exists())
        if rows is None:
            assert not runs, f"{title} missing although {kind} runs finished"
            continue
        seen = set()
        for row in rows[1:]:
            name, frame_label = row[0], row[1]
            if name == "paper":
                paper = json.loads((out / kind / runs[0] / "summary.json").read_text())["paper"]
                for (head, key, digits), cell in zip(columns, row[first:]):
                    if key in paper:
                        _close(cell, paper[key], digits, f"{title} paper {key}")
                continue
            metrics = json.loads((out / kind / name / "metrics.json").read_text())
            values = metrics[FRAMES[frame_label]]
            if first == 3:
                assert row[2] == f"{metrics['n_converged']}/{metrics['n_targets']}"
            for (head, key, digits), cell in zip(columns, row[first:]):
                _close(cell, values[key], digits, f"{title} {name} {frame_label} {key}")
            assert int(row[first + len(columns)]) == metrics["iterations"]
            _close(row[first + len(columns) + 1], metrics["completion_s"], 1,
                   f"{title} {name} time")
            seen.add(name)
        assert seen == set(runs), f"{title}: rows for {sorted(seen)}, runs {runs}"
        checked[kind] = len(seen)
    # the bench's table against bench.csv
    rows = next((r for t, r in tables.items() if t.startswith("Bench")), None)
    if rows is not None and (out / "bench" / "bench.csv").exists():
        bench = pd.read_csv(out / "bench" / "bench.csv")
        bench = bench[bench["status"] == "ok"]
        header = rows[0]
        for row in rows[1:]:
            if row[0] not in set(bench["protocol"]):
                continue            # the paired-differences table follows under the same heading
            part = bench[(bench["protocol"] == row[0]) & (bench["controller"] == row[1])]
            assert int(row[2]) == len(part)
            cell = row[header.index("truth MAE [mm] median")]
            _close(cell, part["truth_mae_mm"].median(), 3, f"bench {row[:2]}")
            _close(row[header.index("converged [%]")], 100 * part["converged_frac"].mean(), 1,
                   f"bench {row[:2]}")
        checked["bench"] = len(rows) - 1
    return checked


# ----------------------------------------------------------------------------- settings
def test_shipped_sections_load_and_scale():
    default, quick, full = (load_reproduce_config(section=s) for s in ("default", "quick", "full"))
    assert quick.grid == (1, 1) and full.grid == (4, 4)
    assert np.prod(quick.grid) < np.prod(default.grid) < np.prod(full.grid)
    for config in (default, quick, full):
        assert set(config.target_controllers) >= {"switching", "switching-paper",
                                                   "open-loop-mechanics", "open-loop-kinematics",
                                                   "mpc"}


def test_bad_settings_are_one_line_errors(tmp_path):
    path = tmp_path / "r.yaml"
    path.write_text("mine:\n  grid: [2, 2]\n  gird: [1, 1]\n")
    with pytest.raises(ReproduceError, match="gird"):
        load_reproduce_config(path, section="mine")
    path.write_text("mine:\n  target_controllers: [switching, nope]\n")
    with pytest.raises(ReproduceError, match="unknown controller 'nope'"):
        load_reproduce_config(path, section="mine")
    with pytest.raises(ReproduceError, match="no section 'other'"):
        load_reproduce_config(path, section="other")
    with pytest.raises(ParamError, match="grid"):
        ReproduceConfig.from_dict({"grid": [0, 2]})


# ----------------------------------------------------------------------------- steps
def test_a_step_is_complete_only_with_its_spec_and_unchanged_outputs(tmp_path):
    folder = tmp_path / "run" / "step"
    folder.mkdir(parents=True)

    def step(spec):
        return Step("s", folder, spec, lambda: None, ("a.txt", "figures/*.png"))

    (folder / "a.txt").write_text("numbers")
    (folder / "figures").mkdir()
    (folder / "figures" / "f.png").write_bytes(b"png")
    assert is_complete(step({"seed": 0})) == (False, "no finished manifest")
    write_manifest(step({"seed": 0}), 1.0)
    assert is_complete(step({"seed": 0}))[0]
    assert is_complete(step({"seed": 1})) == (False, "settings changed")
    (folder / "a.txt").write_text("numberz")              # same size, other content
    assert is_complete(step({"seed": 0})) == (False, "a.txt changed")
    (folder / "a.txt").unlink()
    assert is_complete(step({"seed": 0})) == (False, "a.txt missing")
    with pytest.raises(FileNotFoundError, match="a.txt"):
        write_manifest(step({"seed": 0}), 1.0)             # an output missing: no manifest


# ----------------------------------------------------------------------------- render
def test_markdown_and_html_hold_the_same_table_and_embed_the_figures(tmp_path):
    from matplotlib.figure import Figure as MplFigure
    fig = MplFigure(figsize=(1, 1))
    fig.add_subplot().plot([0, 1])
    fig.savefig(tmp_path / "f.png")
    blocks = [Heading(1, "T"), Para("a `code` & **bold** <x>"),
              Table(["name", "value"], [["a|b", "1.250"]]), Bullets(["one"]),
              Figure("f.png", "the figure"), Figure("missing.png", "gone")]
    md = to_markdown(blocks)
    assert "| a\\|b | 1.250 |" in md and "![the figure](f.png)" in md
    page = to_html(blocks, tmp_path, "T")
    assert "<code>code</code> &amp; <strong>bold</strong> &lt;x&gt;" in page
    assert "<td class=\"l\">a|b</td><td class=\"r\">1.250</td>" in page
    assert page.count("data:image/png;base64,") == 1
    assert "(figure missing.png is missing)" in page


# ----------------------------------------------------------------------------- end to end
def test_small_run_report_matches_its_files_and_resumes(tmp_path, capsys):
    """One target with two controllers: the report's Tables II and III are the files' numbers;
    a re-run skips every complete step; a changed output re-runs only its step."""
    settings = tmp_path / "small.yaml"
    settings.write_text("small:\n  grid: [1, 1]\n  target_controllers: [switching, "
                        "open-loop-kinematics]\n  trajectory_controllers: []\n"
                        "  phantom_controllers: []\n  bench: false\n")
    out = tmp_path / "run"
    args = ["reproduce", "--config", str(settings), "--section", "small", "--out", str(out),
            "--workers", "1"]
    assert main(args) == 0
    checked = _check_report_against_files(out)
    assert checked == {"table2": checked["table2"], "target": 2} and checked["table2"] >= 5
    html = (out / "report.html").read_text()
    md = (out / "report.md").read_text()
    assert html.count("data:image/png;base64,") == md.count("![") > 0
    assert "NOT confirmed" not in md and "confirmed" in md       # the errata re-checked
    capsys.readouterr()

    assert main(args) == 0
    log = capsys.readouterr().out
    assert log.count("skipped") == 4 and " ran " not in log    # identification, errata, 2 targets

    errata = out / "errata" / "errata.json"       # an edited output: only its step runs again
    errata.write_text(errata.read_text().replace('"number"', '"number" ', 1))
    assert main(args) == 0
    log = capsys.readouterr().out
    assert re.search(r"errata\s+ran", log)
    assert re.search(r"target/switching\s+skipped", log)
    assert re.search(r"target/open-loop-kinematics\s+skipped", log)
    _check_report_against_files(out)


@pytest.mark.slow
def test_quick_run_report_matches_its_files(tmp_path):
    """`mammobot-oc reproduce --quick` end to end: every table of the report against the files."""
    out = tmp_path / "quick"
    assert main(["reproduce", "--quick", "--out", str(out)]) == 0
    checked = _check_report_against_files(out)
    assert checked["target"] == 5 and checked["square"] >= 1 and checked["circle"] >= 1
    assert (out / "report.html").stat().st_size > 10_000


def test_readme_set_up_commands_are_reproduce_and_the_ci_test_command():
    """The README's two set-up commands: the first runs `mammobot-oc reproduce`, the second is
    exactly the test command `.ci/run` calls."""
    root = Path(__file__).resolve().parents[1]
    readme = (root / "README.md").read_text()
    blocks = re.findall(r"```bash\n(.*?)\n```", readme, flags=re.S)
    first, second = blocks[0].strip(), blocks[1].strip()
    assert first.endswith("&& mammobot-oc reproduce")
    ci = (root / ".ci" / "run").read_text()
    test_command = second.split("&& ", 2)[-1]      # after the venv and its activation
    assert test_command.startswith("pip install -e")
    assert test_command in ci.splitlines()
