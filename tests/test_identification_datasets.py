"""Curvature datasets: schema, validation errors naming file/column/line, round trip."""

import numpy as np
import pandas as pd
import pytest
import yaml

from mammobot_oc.identification import (SCHEMA, DatasetError, load_curvature_dataset,
                                        save_curvature_dataset)
from mammobot_oc.params import load_robot_params


def _frame(n=6):
    length = np.linspace(20.0, 100.0, n)
    return pd.DataFrame({"length_mm": length, "tendon_disp_mm": np.linspace(0.0, 3.0, n),
                         "pressure_kpa_gauge": np.where(np.arange(n) % 2, 34.0, 4.0),
                         "curvature_per_m": np.linspace(0.0, 25.0, n),
                         "delta_s_mm": np.linspace(-1.0, 2.0, n),
                         "sweep": ["up"] * n, "repeat": [0] * n})


@pytest.fixture
def saved(tmp_path):
    path = tmp_path / "rig.csv"
    save_curvature_dataset(_frame(), path, robot=load_robot_params(warn=False),
                           source={"generator": "tests"})
    return path


def _rewrite_csv(path, edit):
    frame = pd.read_csv(path, dtype=str)
    edited = edit(frame)   # in-place edits return None, others the new frame
    frame = frame if edited is None else edited
    frame.to_csv(path, index=False)


def test_round_trip_keeps_values_in_si(saved):
    ds = load_curvature_dataset(saved)
    frame = _frame()
    # %.10g in the CSV: 10 significant digits survive
    np.testing.assert_allclose(ds.l, frame["length_mm"] * 1e-3, rtol=1e-10)
    np.testing.assert_allclose(ds.l_t0, (frame["length_mm"] - frame["tendon_disp_mm"]) * 1e-3,
                               rtol=1e-10)
    np.testing.assert_allclose(ds.P, frame["pressure_kpa_gauge"] * 1e3, rtol=1e-10)
    np.testing.assert_allclose(ds.delta_s, frame["delta_s_mm"] * 1e-3, rtol=1e-10)
    assert ds.metadata["schema"] == SCHEMA
    assert ds.robot == load_robot_params(warn=False)
    assert len(ds.subset([0, 2])) == 2


def test_saving_is_deterministic(tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    for path in (a, b):
        save_curvature_dataset(_frame(), path, name="same", robot=load_robot_params(warn=False))
    assert a.read_bytes() == b.read_bytes()
    assert a.with_suffix(".yaml").read_bytes() == b.with_suffix(".yaml").read_bytes()


def test_missing_column_names_file_and_column(saved):
    _rewrite_csv(saved, lambda f: f.drop(columns=["pressure_kpa_gauge"]))
    meta = yaml.safe_load(saved.with_suffix(".yaml").read_text())
    del meta["columns"]["pressure_kpa_gauge"]
    saved.with_suffix(".yaml").write_text(yaml.safe_dump(meta))
    with pytest.raises(DatasetError, match=r"rig\.csv: missing required column 'pressure_kpa_gauge'"):
        load_curvature_dataset(saved)


def test_unit_mismatch_in_column_name(saved):
    _rewrite_csv(saved, lambda f: f.rename(columns={"length_mm": "length_cm"}))
    with pytest.raises(DatasetError, match=r"rig\.csv.*'length_cm' is in the wrong unit \(cm\).*"
                                           r"'length_mm'"):
        load_curvature_dataset(saved)


def test_absolute_pressure_is_a_unit_mismatch(saved):
    _rewrite_csv(saved, lambda f: f.rename(columns={"pressure_kpa_gauge": "pressure_kpa_abs"}))
    with pytest.raises(DatasetError, match=r"'pressure_kpa_abs' holds absolute pressure"):
        load_curvature_dataset(saved)


def test_unit_mismatch_in_metadata(saved):
    meta = yaml.safe_load(saved.with_suffix(".yaml").read_text())
    meta["columns"]["curvature_per_m"]["unit"] = "1/mm"
    saved.with_suffix(".yaml").write_text(yaml.safe_dump(meta))
    with pytest.raises(DatasetError, match=r"rig\.yaml: columns: 'curvature_per_m' is declared in "
                                           r"'1/mm'"):
        load_curvature_dataset(saved)


def _set_cell(path, row, column, value):
    frame = pd.read_csv(path, dtype=str, keep_default_na=False)
    frame.loc[row, column] = value
    frame.to_csv(path, index=False)


@pytest.mark.parametrize("row, column, value, message", [
    (3, "curvature_per_m", "", r"column 'curvature_per_m', line 5 \(data row 4\): NaN"),
    (3, "curvature_per_m", "nan", r"column 'curvature_per_m', line 5 \(data row 4\): NaN"),
    (1, "length_mm", "forty", r"column 'length_mm', line 3 \(data row 2\): 'forty' is not a number"),
    (0, "sweep", "sideways", r"column 'sweep', line 2 .*'sideways' is not one of up"),
    (2, "length_mm", "-5", r"column 'length_mm', line 4 .*out of range: must be positive"),
    (2, "tendon_disp_mm", "150", r"column 'tendon_disp_mm', line 4 .*out of range: .*below length"),
    (2, "tendon_disp_mm", "-0.5", r"column 'tendon_disp_mm', line 4 .*out of range: .*0 or more"),
    (2, "pressure_kpa_gauge", "900", r"column 'pressure_kpa_gauge', line 4 .*out of range: .*kPa gauge"),
    (2, "curvature_per_m", "1e5", r"column 'curvature_per_m', line 4 .*out of range: .*full turn"),
    (2, "repeat", "1.5", r"column 'repeat', line 4 .*out of range: .*non-negative integer"),
])
def test_bad_value_names_file_column_and_line(saved, row, column, value, message):
    _set_cell(saved, row, column, value)
    with pytest.raises(DatasetError, match=r"rig\.csv: " + message):
        load_curvature_dataset(saved)


def test_unknown_column_and_undescribed_column(saved):
    _rewrite_csv(saved, lambda f: f.assign(operator="alice"))
    with pytest.raises(DatasetError, match=r"unknown column 'operator'"):
        load_curvature_dataset(saved)


def test_extra_column_described_in_metadata_is_carried(tmp_path):
    frame = _frame()
    frame["temperature_c"] = 21.0
    path = tmp_path / "extra.csv"
    ds = save_curvature_dataset(frame, path, robot=load_robot_params(warn=False),
                                extra={"temperature_c": {"unit": "degC", "description": "room"}})
    assert "temperature_c" in ds.frame.columns


def test_missing_files_and_bad_metadata(saved, tmp_path):
    with pytest.raises(DatasetError, match=r"nope\.csv: no such dataset file"):
        load_curvature_dataset(tmp_path / "nope.csv")
    meta_path = saved.with_suffix(".yaml")
    text = meta_path.read_text()
    meta_path.unlink()
    with pytest.raises(DatasetError, match=r"rig\.yaml: no metadata file for .*rig\.csv"):
        load_curvature_dataset(saved)
    meta = yaml.safe_load(text)
    meta["schema"] = "something/else"
    meta_path.write_text(yaml.safe_dump(meta))
    with pytest.raises(DatasetError, match=r"rig\.yaml: schema is 'something/else'"):
        load_curvature_dataset(saved)
    meta["schema"] = SCHEMA
    meta["colour"] = "blue"
    meta_path.write_text(yaml.safe_dump(meta))
    with pytest.raises(DatasetError, match=r"rig\.yaml: unknown key 'colour'"):
        load_curvature_dataset(saved)
    del meta["colour"]
    meta["robot"]["r_c"] = "0.6 kPa"
    meta_path.write_text(yaml.safe_dump(meta))
    with pytest.raises(DatasetError, match=r"rig\.yaml: robot: r_c"):
        load_curvature_dataset(saved)


def test_tip_columns_come_in_pairs(tmp_path):
    frame = _frame()
    frame["tip_x_mm"] = 1.0
    with pytest.raises(DatasetError, match=r"'tip_x_mm' needs its partner 'tip_y_mm'"):
        save_curvature_dataset(frame, tmp_path / "tip.csv")


def test_missing_geometry_warns_and_uses_table_1(tmp_path):
    from mammobot_oc.params import ParamWarning
    path = tmp_path / "nogeom.csv"
    with pytest.warns(ParamWarning):
        save_curvature_dataset(_frame(), path, robot={"r_c": "0.6 mm"})
    with pytest.warns(ParamWarning, match=r"nogeom\.yaml: robot: no t, r_s, r_t, r_o; using Table I"):
        ds = load_curvature_dataset(path)
    assert ds.robot.r_s == load_robot_params(warn=False).r_s


@pytest.mark.parametrize("header_edit, message", [
    (lambda h: h.replace("delta_s_mm", "curvature_per_m"),
     r"rig\.csv: column 'curvature_per_m' appears more than once"),
    (lambda h: h.replace("delta_s_mm", ""), r"rig\.csv: line 1: column 5 of the header has no name"),
    (lambda h: h.replace(",", ";"), r"rig\.csv: line 1: .*separated by ;, the schema's CSV by commas"),
])
def test_header_problems_are_named(saved, header_edit, message):
    # (pandas renames a repeated name to 'name.1', which used to surface as an unknown column)
    lines = saved.read_text().splitlines(keepends=True)
    lines[0] = header_edit(lines[0])
    if ";" in lines[0]:
        lines = [line.replace(",", ";") for line in lines]
    saved.write_text("".join(lines))
    with pytest.raises(DatasetError, match=message):
        load_curvature_dataset(saved)


@pytest.mark.parametrize("text, message", [("", r"rig\.csv: cannot read as CSV"),
                                           (None, r"rig\.csv: the dataset has no rows")])
def test_empty_file_and_header_only(saved, text, message):
    saved.write_text(saved.read_text().splitlines(keepends=True)[0] if text is None else text)
    with pytest.raises(DatasetError, match=message):
        load_curvature_dataset(saved)
