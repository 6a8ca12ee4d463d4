"""The shipped curvature sweep: regenerates byte for byte, loads, and separates the models."""

import hashlib
import importlib.util
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import least_squares

from mammobot_oc.identification.datasets import load_curvature_dataset
from mammobot_oc.models import get_model

FOLDER = Path(__file__).resolve().parents[1] / "datasets" / "curvature_sweep"
CSV = FOLDER / "curvature_sweep.csv"


def load_generator():
    spec = importlib.util.spec_from_file_location("curvature_sweep_generate", FOLDER / "generate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def sha256(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def test_regenerating_reproduces_the_committed_files(tmp_path):
    # the whole sweep takes about 5 s: regenerate it all and compare the hashes
    path = load_generator().generate(tmp_path)
    assert sha256(path) == sha256(CSV)
    assert sha256(path.with_suffix(".yaml")) == sha256(CSV.with_suffix(".yaml"))


@pytest.fixture(scope="module")
def dataset():
    return load_curvature_dataset(CSV)


def test_dataset_follows_the_schema_and_protocol(dataset):
    f = dataset.frame
    assert len(dataset) == 2 * 9 * 3 * 21
    assert set(f["length_mm"]) == set(map(float, range(20, 101, 10)))
    np.testing.assert_allclose(sorted(set(f["pressure_kpa_gauge"])), [3.675, 33.675])
    assert set(f["sweep"]) == {"up", "down"} and f["tendon_disp_mm"].max() == 5.0
    meta = dataset.metadata
    assert meta["source"]["seed"] == 1 and meta["source"]["twin_version"]
    assert set(meta["robot"]) == {"r_c", "t", "r_t", "r_s", "r_o"}
    np.testing.assert_allclose(dataset.robot.r_o, 0.725e-3)
    assert CSV.stat().st_size < 2_000_000                   # small enough to commit


def test_measurement_noise_is_as_stated(dataset):
    f = dataset.frame
    err = np.concatenate([f["tip_x_mm"] - f["true_tip_x_mm"], f["tip_y_mm"] - f["true_tip_y_mm"]])
    # 2268 draws of N(0, 0.2 mm): the sample sd is within 5 % of 0.2 mm (its own sd is 1.5 %)
    np.testing.assert_allclose(np.std(err), 0.2, rtol=0.05)
    np.testing.assert_allclose(np.mean(err), 0.0, atol=0.02)   # 4 sigma of the mean


def mae(model, ds, params=None):
    return float(np.mean(np.abs(model.curvature(ds.l, ds.l_t0, ds.P, params=params) - ds.kappa)))


def test_kinematics_over_predict_and_mechanics_fit(dataset):
    k1 = get_model("K1", dataset.robot)
    m2 = get_model("M2", dataset.robot)
    pred = k1.curvature(dataset.l, dataset.l_t0, dataset.P)
    pulled = dataset.tendon_disp > 0
    # the tendon stretches: inextensible kinematics over-predict the curvature everywhere
    assert np.all(pred[pulled] > dataset.kappa[pulled])
    fit = least_squares(lambda lp: m2.curvature(dataset.l, dataset.l_t0, dataset.P,
                                                params=np.exp(lp)) - dataset.kappa,
                        np.log([1e-4, 1e9]), method="lm")
    # Table II's ordering: K1 (75.6 1/m in the paper) far above a fitted M2 (4.5 1/m)
    assert mae(k1, dataset) > 10.0 * mae(m2, dataset, np.exp(fit.x))


def test_generator_rejects_a_negative_seed(tmp_path, capsys):
    # (numpy's seed check used to end the script in a traceback)
    with pytest.raises(SystemExit) as exit_:
        load_generator().main(["--seed", "-1", "--out", str(tmp_path)])
    assert exit_.value.code == 2 and "--seed: must be 0 or more" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())
