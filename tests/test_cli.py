"""The command line: the models table, and bad input reported in one line."""

import subprocess
import sys

from mammobot_oc.cli import main


def test_models_table_lists_every_model(capsys):
    assert main(["models", "--length-mm", "50", "--tendon-mm", "0", "2", "--pressure-kpa", "4"]) == 0
    out = capsys.readouterr().out
    for name in ("K1", "K2", "M1", "M2", "M3"):
        assert name in out
    assert "[1/m]" in out and "item 5" in out     # Table I warnings are shown to the user
    assert len([line for line in out.splitlines() if line.strip().startswith("50.0")]) == 2


def test_bad_parameter_file_is_one_clear_line(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("r_c: 0.6 mm\nradius: 3 mm\n")
    assert main(["models", "--params", str(bad)]) == 1
    err = capsys.readouterr().err
    assert "unknown key 'radius'" in err and "bad.yaml" in err and "Traceback" not in err


def test_console_entry_point_runs():
    out = subprocess.run([sys.executable, "-m", "mammobot_oc", "--help"], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0 and "models" in out.stdout
