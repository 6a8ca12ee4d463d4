"""``identify`` against hostile inputs (issue 14, part 1): errors on the right line, a degenerate
dataset refused before any fit, outputs written all or nothing, and exit 130 on Ctrl-C."""

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mammobot_oc.cli import main
from mammobot_oc.identification import (DatasetError, load_curvature_dataset,
                                        save_curvature_dataset)
from mammobot_oc.identification import study as study_module
from mammobot_oc.models import get_model
from mammobot_oc.params import load_robot_params

REPO = Path(__file__).resolve().parents[1]
ROBOT = load_robot_params(warn=False).replace(r_o=0.295e-3)


@pytest.fixture
def user_csv(tmp_path):
    """A small sweep in the schema: MC with noise on 5 lengths x 4 pulls x 2 pressures."""
    L, D, P = (a.ravel() for a in np.meshgrid([20.0, 40.0, 60.0, 80.0, 100.0],
                                              [0.0, 1.0, 2.0, 3.0], [4.0, 34.0]))
    kappa = get_model("MC", ROBOT).curvature(L * 1e-3, (L - D) * 1e-3, P * 1e3,
                                             params=[3e-4, 4e10])
    frame = pd.DataFrame({"length_mm": L, "tendon_disp_mm": D, "pressure_kpa_gauge": P,
                          "curvature_per_m": kappa + np.random.default_rng(3).normal(0, 0.3, L.size),
                          "sweep": "up"})
    path = tmp_path / "rig.csv"
    save_curvature_dataset(frame, path, robot=ROBOT)
    return path


def _lines(path):
    return path.read_text().splitlines(keepends=True)


# ---------------------------------------------------------------------------- the right line
def test_error_after_blank_lines_names_the_file_line(user_csv):
    lines = _lines(user_csv)
    # two blank lines (the reader skips them) before data row 4, which holds a bad value
    bad = lines[4].split(",")
    bad[1] = "x"
    lines[4] = ",".join(bad)
    user_csv.write_text("".join(lines[:2] + ["\n", "   \n"] + lines[2:]))
    with pytest.raises(DatasetError, match=r"rig\.csv: column 'tendon_disp_mm', line 7 "
                                           r"\(data row 4\): 'x' is not a number"):
        load_curvature_dataset(user_csv)


def test_error_after_a_quoted_multi_line_cell_names_the_file_line(user_csv):
    lines = _lines(user_csv)
    # data row 2's sweep cell is quoted and spans two lines, so data row 5 is on line 7, not 6
    first = lines[2].rstrip("\n").rsplit(",", 1)[0]
    lines[2] = first + ',"up\nstill up"\n'
    bad = lines[5].split(",")
    bad[3] = "NaN"
    lines[5] = ",".join(bad)
    user_csv.write_text("".join(lines))
    with pytest.raises(DatasetError, match=r"column 'curvature_per_m', line 7 \(data row 5\): "
                                           r"NaN"):
        load_curvature_dataset(user_csv)
    # and the cell itself is named by the lines it spans
    lines[5] = lines[5].replace("NaN", "1.5")
    user_csv.write_text("".join(lines))
    with pytest.raises(DatasetError, match=r"column 'sweep', lines 3-4 \(data row 2\): "
                                           r"'up\\nstill up' is not one of up, down"):
        load_curvature_dataset(user_csv)


def test_fast_and_text_reading_give_the_same_dataset(user_csv, tmp_path):
    # the C reader parses the numbers when it can; a file it cannot parse is read as text and
    # validated cell by cell: a valid file gives the same frame either way
    fast = load_curvature_dataset(user_csv)
    quoted = tmp_path / "quoted.csv"
    frame = pd.read_csv(user_csv, dtype=str)
    frame.to_csv(quoted, index=False, quoting=1)          # every cell quoted, still numbers
    (tmp_path / "quoted.yaml").write_text(user_csv.with_suffix(".yaml").read_text())
    again = load_curvature_dataset(quoted)
    pd.testing.assert_frame_equal(fast.frame, again.frame)


# ---------------------------------------------------------------------------- degenerate data
def test_all_zero_tendon_displacements_are_refused_before_any_fit(tmp_path, user_csv, capsys):
    frame = pd.read_csv(user_csv)
    frame["tendon_disp_mm"] = 0.0
    frame.to_csv(user_csv, index=False)
    out = tmp_path / "o"
    code = main(["identify", "--data", str(user_csv), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 1
    assert ("rig.csv: column 'tendon_disp_mm' is 0 mm on every row; identification needs the "
            "curvature at two or more tendon displacements") in err
    assert "fitting" not in err and "Traceback" not in err          # before any fit
    assert not out.exists()


# ---------------------------------------------------------------------------- all or nothing
def test_a_run_without_the_figure_leaves_no_figure_of_an_earlier_run(tmp_path, user_csv):
    out = tmp_path / "o"
    assert main(["identify", "--data", str(user_csv), "--out", str(out), "--models", "MC",
                 "--folds", "0"]) == 0
    assert (out / "fig5.png").is_file()
    assert main(["identify", "--data", str(user_csv), "--out", str(out), "--models", "M2",
                 "--folds", "0", "--no-figure"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["fits.json", "params.yaml",
                                                     "residuals.csv", "table2.csv"]
    assert list(pd.read_csv(out / "table2.csv")["model"]) == ["M2"]


def test_an_interrupt_while_writing_leaves_the_earlier_outputs_whole(tmp_path, user_csv,
                                                                     monkeypatch, capsys):
    out = tmp_path / "o"
    assert main(["identify", "--data", str(user_csv), "--out", str(out), "--models", "MC",
                 "--folds", "0"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def interrupted_save(self, *args, **kwargs):
        raise KeyboardInterrupt                  # Ctrl-C while the figure is saved

    from matplotlib.figure import Figure
    monkeypatch.setattr(Figure, "savefig", interrupted_save)
    code = main(["identify", "--data", str(user_csv), "--out", str(out), "--models", "M2",
                 "--folds", "0"])
    assert code == 130
    assert "interrupted" in capsys.readouterr().err
    # nothing of the interrupted run, nothing lost of the earlier one, no staging folder left
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_an_error_while_writing_leaves_the_earlier_outputs_whole(tmp_path, user_csv,
                                                                 monkeypatch, capsys):
    out = tmp_path / "o"
    assert main(["identify", "--data", str(user_csv), "--out", str(out), "--models", "MC",
                 "--folds", "0", "--no-figure"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(study_module.json, "dumps", full_disk)      # while fits.json is written
    assert main(["identify", "--data", str(user_csv), "--out", str(out), "--models", "M2",
                 "--folds", "0"]) == 1
    assert "No space left on device" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


_F_SETPIPE_SZ = 1031          # Linux fcntl: set a pipe's capacity


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="pipe capacity is set via fcntl "
                    "on Linux")
@pytest.mark.parametrize("inherited", ["default", "ignored"])
@pytest.mark.parametrize("after", ["fitting M1", "MC: MAE"])
def test_ctrl_c_exits_130_wherever_it_lands(tmp_path, user_csv, after, inherited):
    # SIGINT during a fit, and after the last fit (writing the outputs, printing the tables, the
    # end of main, the exit): always 130 with a message, never a traceback or a death by signal.
    # Deterministic without timing: stdout is a pipe of 4 KiB that is not read until the signal
    # has been sent, and the command prints more than that, so the process is still alive (at
    # the latest blocked on its output) whenever the signal arrives.
    import fcntl
    read_end, write_end = os.pipe()
    fcntl.fcntl(write_end, _F_SETPIPE_SZ, 4096)
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-c", "import sys; from mammobot_oc.cli import main; "
                             "sys.exit(main())", "identify", "--out", str(tmp_path / "o"),
                             "--data", str(user_csv), "--no-figure", "--folds", "0", "--details"],
                            stdout=write_end, stderr=subprocess.PIPE, text=True, env=env,
                            # a job started in the background inherits SIGINT ignored (so did this
                            # test's child after an earlier test of the suite left it so)
                            preexec_fn=(lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
                            if inherited == "ignored" else None)
    os.close(write_end)
    try:
        for line in proc.stderr:
            if after in line:
                break
        proc.send_signal(signal.SIGINT)
        with os.fdopen(read_end, "rb") as stdout:
            printed = stdout.read()
        err = proc.stderr.read()
        proc.wait(timeout=120)
    finally:
        proc.kill()
    assert len(printed) > 4096 or proc.returncode == 130     # the premise: more than the pipe
    assert proc.returncode == 130, (proc.returncode, err[-2000:])
    assert "Traceback" not in err
    assert "interrupted" in err
