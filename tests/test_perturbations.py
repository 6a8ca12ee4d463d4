"""Perturbation profiles (issue 13 item 1): each does what it says, off changes nothing, seeded."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from mammobot_oc.cli import main
from mammobot_oc.control import Reference, make_controller, run
from mammobot_oc.experiments import ExperimentConfig, ExperimentError, load_protocols, run_experiment
from mammobot_oc.experiments.growth_trace import fig_growth_trace, growth_trace_stats
from mammobot_oc.experiments.protocols import PROTOCOLS_FILE
from mammobot_oc.hardware import Command
from mammobot_oc.rig import (GroundTruth, ObserverPerturbations, Perturbations, PerturbedObserver,
                             RigError, TruthObserver, load_perturbations, load_rig)
from mammobot_oc.rig.vision import VisionObserver
from mammobot_oc.twin import (ActuatorPositions, GrowthStall, ParameterSpread, SheathSetback, Twin,
                              TwinPerturbations, load_twin_params, spread_params)

#: A binomial or mean estimate is within 4 standard errors of its expectation (fixed seeds: this
#: is a check of the formula, not of luck; 4 sigma leaves room for other fixed seeds too).
STAT_SIGMAS = 4.0
#: Float rounding of lengths summed over a few hundred twin steps (m).
LENGTH_TOL_M = 1e-12
#: Noise statistics of 4000 draws: the sample standard deviation is within 5 % of the true one.
NOISE_STD_RTOL = 0.05

P_HIGH, P_LOW = 34e3, 4e3        # gauge (Pa): the duty cycle's 135 / 105 kPa absolute
FEED_RAD = math.radians(10.0)    # the duty cycle's channel step


@pytest.fixture(scope="module")
def params():
    # no backlash on the channel: every cycle's feed is exactly one step
    return load_twin_params().with_values({"axial.channel_backlash": 0.0})


def _growth_cycles(twin: Twin, n: int):
    """``n`` bare growth duty cycles on the twin (channel only, catheter retracted): per cycle the
    sheath length after the high phase, after the low phase, and whether the cycle stalled."""
    twin.reset()
    high, low, stalled = [], [], []
    for k in range(1, n + 1):
        feed = ActuatorPositions(channel=k * FEED_RAD)
        first = twin.step(feed, pressure=P_HIGH, dt=0.5)
        st = twin.step(feed, pressure=P_HIGH, dt=0.5)
        high.append(st.sheath_length)
        stalled.append(first.growth_stall)
        twin.step(feed, pressure=P_LOW, dt=0.5)
        st = twin.step(feed, pressure=P_LOW, dt=0.5)
        low.append(st.sheath_length)
    return np.array(high), np.array(low), np.array(stalled)


def test_everything_is_off_by_default():
    p = Perturbations()
    assert not p.active and not p.twin.active and not p.observer.active
    assert p.summary() == "perturbations: none"
    assert load_perturbations(None) == p
    assert load_perturbations({}) == p


def test_off_profiles_leave_the_twin_bit_identical(params):
    plain = Twin(params, seed=3)
    off = Twin(params, seed=3, perturbations=TwinPerturbations())
    assert off.params is off.base_params                      # no spread drawn
    a, b = _growth_cycles(plain, 5), _growth_cycles(off, 5)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_a_growth_stall_loses_the_growth_of_its_cycle(params):
    # a stall shorter than the high phase costs exactly its own cycle: growth per cycle (1 - p) g
    p, n = 0.3, 200
    stall = GrowthStall(probability=p, duration=(0.6, 0.9))
    twin = Twin(params, seed=11, perturbations=TwinPerturbations(stall=stall))
    high, _, stalled = _growth_cycles(twin, n)
    per_cycle = params.axial.feed_ratio * FEED_RAD * params.drive.channel_per_rad
    # what the twin did is what the stalls say: every unstalled cycle everts one step
    np.testing.assert_allclose(high[-1], (n - stalled.sum()) * per_cycle, atol=LENGTH_TOL_M * n)
    grown = np.diff(np.concatenate([[0.0], high]))
    np.testing.assert_allclose(grown[stalled], 0.0, atol=LENGTH_TOL_M)
    # and the stalls come at the configured rate
    assert abs(stalled.mean() - p) <= STAT_SIGMAS * math.sqrt(p * (1 - p) / n)
    assert abs(grown.mean() / per_cycle - (1 - p)) <= STAT_SIGMAS * math.sqrt(p * (1 - p) / n)


def test_a_long_stall_spans_the_next_growth_phase(params):
    # the trace's 3.5 s stall outlasts a 2 s cycle: the next cycle's feed slips too
    stall = GrowthStall(probability=1.0, duration=(3.5, 3.5))
    twin = Twin(params, seed=0, perturbations=TwinPerturbations(stall=stall))
    high, _, stalled = _growth_cycles(twin, 4)
    assert stalled.all() and np.all(high == 0.0)
    twin.reset()
    feed = ActuatorPositions(channel=FEED_RAD)
    flags = [twin.step(feed, pressure=P_HIGH if (k // 10) % 2 == 0 else P_LOW, dt=0.1).growth_stall
             for k in range(60)]
    assert flags[:35] == [True] * 35 and not any(flags[35:40])    # 3.5 s in 0.1 s steps, then
    assert flags[40]                                               # the next onset stalls again


def test_sheath_sets_back_in_each_low_phase_and_regrows(params):
    mean, spread, n = 2.75e-3, 0.75e-3, 40
    setback = SheathSetback(mean=mean, spread=spread, duration=0.5)
    twin = Twin(params, seed=5, perturbations=TwinPerturbations(setback=setback))
    high, low, _ = _growth_cycles(twin, n)
    ax = params.axial
    per_cycle = ax.feed_ratio * FEED_RAD * params.drive.channel_per_rad
    # the high phase re-everts the set-back as fast as growth goes (1 s at 34 kPa: 4.4 mm, more
    # than the largest set-back and one step), up to the fed material: the staircase peaks
    regrown = np.minimum(np.concatenate([[0.0], low[:-1]]) + ax.growth_rate * (P_HIGH - ax.p_threshold),
                         per_cycle * np.arange(1, n + 1))
    np.testing.assert_allclose(high, regrown, atol=LENGTH_TOL_M * n)
    np.testing.assert_allclose(high, per_cycle * np.arange(1, n + 1), atol=LENGTH_TOL_M * n)
    back = high - low
    later = back[4:]                                  # early cycles are clipped at zero length
    assert np.all(later >= mean - spread - LENGTH_TOL_M) and np.all(later <= mean + spread + LENGTH_TOL_M)
    sem = spread / math.sqrt(3) / math.sqrt(len(later))
    assert abs(later.mean() - mean) <= STAT_SIGMAS * sem
    np.testing.assert_allclose(back[0], per_cycle, atol=LENGTH_TOL_M)   # never below zero length


@pytest.mark.parametrize("growth_rate", [0.1e-6, 0.06e-6])
def test_a_slow_growing_twin_sets_back_less_and_still_grows(params, growth_rate):
    # the trace's 2-3.5 mm set-back on a twin whose 1 s growth phase can evert only 3 or 1.8 mm:
    # unscaled it would take back all a high phase regrows; scaled, the largest set-back is
    # max_fraction of the phase's capacity, so every zig-zag keeps a net growth
    mean, spread, n = 2.75e-3, 0.75e-3, 60
    slow = params.with_values({"axial.growth_rate": growth_rate})
    setback = SheathSetback(mean=mean, spread=spread, duration=0.5, max_fraction=0.8)
    twin = Twin(slow, seed=5, perturbations=TwinPerturbations(setback=setback))
    high, low, _ = _growth_cycles(twin, n)
    capacity = growth_rate * (P_HIGH - slow.axial.p_threshold) * 1.0      # one 1 s growth phase
    scale = min(1.0, setback.max_fraction * capacity / (mean + spread))
    back = (high - low)[4:]                        # the first cycles are clipped at zero length
    assert np.all(back >= (mean - spread) * scale - LENGTH_TOL_M)
    assert np.all(back <= (mean + spread) * scale + LENGTH_TOL_M)
    assert np.all(back <= setback.max_fraction * capacity + LENGTH_TOL_M)
    # every zig-zag grows: the high point rises by the feed of a cycle, or, where the sheath
    # lags its feed, by at least what the capacity leaves after the largest set-back
    per_cycle = slow.axial.feed_ratio * FEED_RAD * slow.drive.channel_per_rad
    least = min(per_cycle, (1.0 - setback.max_fraction) * capacity)
    assert np.all(np.diff(high) >= least - LENGTH_TOL_M * n)
    # the same set-back unscaled (max_fraction 1 and a capacity below the draws) stops growth
    if capacity < mean - spread:
        stuck = Twin(slow, seed=5, perturbations=TwinPerturbations(
            setback=SheathSetback(mean=mean, spread=spread, duration=0.5, max_fraction=1.0)))
        _, low_stuck, _ = _growth_cycles(stuck, n)
        assert low_stuck[-1] < low[-1]


def test_parameter_spread_is_per_run_seeded_and_mean_one(params):
    spread = ParameterSpread(friction_cv=0.3, creep_cv=0.3, backlash=0.05e-3)
    twin = Twin(params, seed=4, perturbations=TwinPerturbations(spread=spread))
    again = Twin(params, seed=4, perturbations=TwinPerturbations(spread=spread))
    assert twin.params == again.params and twin.params != params and twin.base_params is params
    names = ("tendon.mu", "axial.tail_mu", "axial.roller_grip")
    ratios = np.array([[spread_params(params, spread, seed).value(n) / params.value(n) for n in names]
                       for seed in range(400)])
    sem = 0.3 / math.sqrt(len(ratios))
    assert np.all(np.abs(ratios.mean(axis=0) - 1.0) <= STAT_SIGMAS * sem)
    np.testing.assert_allclose(ratios.std(axis=0), 0.3, rtol=0.15)
    backlash = np.array([spread_params(params, spread, s).tendon.backlash for s in range(400)])
    assert backlash.min() >= 0.0 and backlash.max() > params.tendon.backlash
    # friction spread alone leaves the others exactly where they were
    friction = spread_params(params, ParameterSpread(friction_cv=0.3), 1)
    assert friction.axial.roller_grip == params.axial.roller_grip
    assert friction.tendon.backlash == params.tendon.backlash


class _Clock:
    """Rig time of a still robot's truth, advancing ``dt`` per observation."""

    def __init__(self, dt):
        self.dt, self.t = dt, 0.0

    def __call__(self):
        self.t += self.dt
        return GroundTruth(t=self.t, catheter_tip=[0.01, 0.05, 0.0], sheath_tip=[0.01, 0.048, 0.0],
                           catheter_length_m=0.05, sheath_length_m=0.048, catheter_tangent=[0, 1, 0])


def test_dropouts_come_at_the_rate_in_bursts_and_noise_is_gaussian():
    rate, burst, dt, n = 0.1, 0.5, 0.1, 4000
    settings = ObserverPerturbations(noise=0.2e-3, dropout=rate, burst=burst)
    truth = _Clock(dt)
    obs = PerturbedObserver(TruthObserver(truth), settings, seed=2, tangent=lambda: np.array([0, 1, 0]))
    obs.open()
    seen = [obs.observe() for _ in range(n)]
    lost = np.array([[not o.valid, not o.sheath_valid] for o in seen])
    # sampled every dt the process is a Markov chain: lost stays lost with q, its lag-one
    # correlation is rho = exp(-dt / tau), tau = burst (1 - rate); the rate's standard error grows
    # by sqrt((1 + rho) / (1 - rho)) and a run of lost observations lasts 1 / (1 - q) on average
    rho = math.exp(-dt / (burst * (1 - rate)))
    q = rate + (1 - rate) * rho
    sem = math.sqrt(rate * (1 - rate) / n * (1 + rho) / (1 - rho))
    assert np.all(np.abs(lost.mean(axis=0) - rate) <= STAT_SIGMAS * sem)
    runs = np.diff(np.flatnonzero(np.diff(np.concatenate([[0], lost[:, 0].astype(int), [0]]))))[::2]
    mean_run = 1 / (1 - q)
    assert abs(runs.mean() - mean_run) <= STAT_SIGMAS * math.sqrt(q) / (1 - q) / math.sqrt(len(runs))
    # bursts in seconds: sampled ten times as often, a dropout lasts as long on the rig clock
    fine = PerturbedObserver(TruthObserver(_Clock(dt / 10)), settings, seed=2)
    fine.open()
    lost_fine = np.array([not fine.observe().valid for _ in range(4 * n)])
    runs_fine = np.diff(np.flatnonzero(np.diff(np.concatenate([[0], lost_fine.astype(int), [0]]))))[::2]
    # (a run of lost observations then lasts about burst / (dt / 10) observations: geometric, so
    # its standard deviation is about its mean)
    assert abs(runs_fine.mean() * dt / 10 - burst) <= STAT_SIGMAS * burst / math.sqrt(len(runs_fine)) + dt
    ok = [o for o in seen if o.valid and o.sheath_valid]
    base = _Clock(0.0)()
    err = np.array([o.catheter_tip - base.catheter_tip for o in ok])
    np.testing.assert_allclose(err.std(axis=0), 0.2e-3, rtol=NOISE_STD_RTOL)
    # the lead follows the noisy tips along the tangent
    lead = np.array([o.catheter_lead_m for o in ok])
    np.testing.assert_allclose(lead, [o.catheter_tip[1] - o.sheath_tip[1] for o in ok], atol=1e-15)
    dropped = [o for o in seen if not o.valid]
    assert all(np.all(np.isnan(o.catheter_tip)) and o.reason == "dropout (perturbation)"
               and o.confidence == 0.0 and math.isnan(o.catheter_lead_m) for o in dropped)
    # independent dropouts without a burst duration
    independent = PerturbedObserver(TruthObserver(_Clock(dt)), ObserverPerturbations(dropout=rate), seed=2)
    independent.open()
    flags = np.array([not independent.observe().valid for _ in range(n)])
    assert abs(flags.mean() - rate) <= STAT_SIGMAS * math.sqrt(rate * (1 - rate) / n)
    assert abs(np.corrcoef(flags[1:], flags[:-1])[0, 1]) <= STAT_SIGMAS / math.sqrt(n)
    # the same seed replays the same observations after open()
    truth.t = 0.0
    obs.open()
    again = [obs.observe() for _ in range(50)]
    np.testing.assert_array_equal([o.catheter_tip for o in again], [o.catheter_tip for o in seen[:50]])


def test_the_observer_wrapper_goes_on_truth_and_vision_observers():
    pert = {"observer": {"noise": "0.1 mm", "dropout": 0.05}}
    sim = load_rig("sim", perturbations=pert)
    assert isinstance(sim.observer, PerturbedObserver) and isinstance(sim.observer.inner, TruthObserver)
    vision = load_rig("vision-sim", perturbations=pert)
    assert isinstance(vision.observer, PerturbedObserver)
    assert isinstance(vision.observer.inner, VisionObserver)
    assert vision.observer.frame_source is vision.observer.inner.frame_source   # extras pass through
    assert not isinstance(load_rig("sim").observer, PerturbedObserver)
    twin_only = load_rig("sim", perturbations={"stall": {"probability": 0.1}})
    assert not isinstance(twin_only.observer, PerturbedObserver)


def test_setback_on_the_sim_rig_is_in_the_truth_and_reports_stay_the_servos():
    pert = {"setback": {"mean": "2 mm", "spread": "0 mm"}}
    lengths, reports = {}, {}
    for name, p in (("off", None), ("on", pert)):
        with load_rig("sim", seed=1, perturbations=p) as rig:
            rows = [rig.executor.apply(Command("grow", rig.limits.insert_per_cycle_m)) for _ in range(8)]
            lengths[name] = rig.truth().sheath_length_m
            reports[name] = [(r.insert_travel_m, r.channel_travel_m, r.catheter_length_m) for r in rows]
    assert reports["on"] == reports["off"]                   # the servos did the same
    np.testing.assert_allclose(lengths["off"] - lengths["on"], 2e-3, atol=1e-9)


def test_bad_perturbation_files_give_one_line_naming_file_and_key(tmp_path, capsys):
    bad = tmp_path / "pert.yaml"
    bad.write_text("setback:\n  mean: 2 mm\n  sprad: 1 mm\n")
    with pytest.raises(RigError, match=r"pert.yaml: setback: unknown key 'sprad'"):
        load_perturbations(bad)
    bad.write_text("wobble: {}\n")
    with pytest.raises(RigError, match=r"pert.yaml: unknown key 'wobble' for perturbations"):
        load_perturbations(bad)
    bad.write_text("stall:\n  probability: 2\n")
    with pytest.raises(RigError, match=r"pert.yaml: stall: probability = 2.*out of range"):
        load_perturbations(bad)
    bad.write_text("setback:\n  mean: 2\n")
    with pytest.raises(RigError, match=r"pert.yaml: setback: mean"):
        load_perturbations(bad)
    with pytest.raises(RigError, match="no such file"):
        load_perturbations(tmp_path / "missing.yaml")
    with pytest.raises(ExperimentError, match="--perturbations: .*pert.yaml"):
        run_experiment(ExperimentConfig("target", out=str(tmp_path / "x"), perturbations=str(bad)))
    bad.write_text("observer:\n  noize: 1 mm\n")
    assert main(["experiment", "target", "--perturbations", str(bad), "--out", str(tmp_path / "y"),
                 "--no-progress"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "pert.yaml: observer: unknown key 'noize'" in err


def test_the_shipped_profile_has_every_profile_on():
    p = load_perturbations("shipped")
    assert p.stall.active and p.setback.active and p.spread.active and p.observer.active


def _cycles(path):
    frame = pd.read_csv(path)
    return frame.drop(columns=[c for c in frame.columns if c.endswith("_wall_ms")])


#: One target, 15 cycles: long enough for stalls, set-backs and dropouts to show, short to run.
SHORT_TARGET_M = np.array([[3e-3, 30e-3]])
SHORT_CYCLES = 15


@pytest.fixture(scope="module")
def switching():
    return make_controller("switching")


def _short_run(path, controller, *, seed, perturbations, cycles=SHORT_CYCLES):
    with load_rig("sim", seed=seed, perturbations=perturbations) as rig:
        run(rig, controller, Reference(SHORT_TARGET_M), log=path,
            rules=load_protocols().stop.replace(max_cycles=cycles))
    return _cycles(path)


def test_same_seed_same_cycles_with_perturbations_on(tmp_path, switching):
    # through run_experiment (config.yaml records the profiles and the drawn spread) ...
    protocols = yaml.safe_load(Path(PROTOCOLS_FILE).read_text())
    protocols["stop"]["max_cycles"] = SHORT_CYCLES
    (tmp_path / "protocols.yaml").write_text(yaml.safe_dump(protocols))
    (tmp_path / "targets.csv").write_text("x_mm,y_mm\n3,30\n")
    result = run_experiment(ExperimentConfig(
        "target", out=str(tmp_path / "a"), targets=str(tmp_path / "targets.csv"), seed=2,
        protocols=str(tmp_path / "protocols.yaml"), progress=False, perturbations="shipped"))
    a = _cycles(result.paths["cycles"])
    record = yaml.safe_load(result.paths["config"].read_text())["perturbations"]
    assert record["settings"] == load_perturbations("shipped").to_dict()
    assert record["drawn"]["tendon.mu"]["drawn"] != record["drawn"]["tendon.mu"]["base"]
    # ... and again straight through the runner: the same seed gives the same log
    b = _short_run(tmp_path / "b.csv", switching, seed=2, perturbations=load_perturbations("shipped"))
    pd.testing.assert_frame_equal(a, b)
    c = _short_run(tmp_path / "c.csv", switching, seed=3, perturbations=load_perturbations("shipped"),
                   cycles=8)
    assert not a.iloc[:len(c) - 1].equals(c.iloc[:-1])          # another seed, other draws
    # the noise and the set-back are in the log: observed tips off the truth by about 0.2 mm, the
    # sheath behind the catheter by about the set-back after each growth cycle
    seen = a[a["obs_valid"].astype(bool) & a["truth_catheter_x_mm"].notna()]
    off = (seen["obs_catheter_x_mm"] - seen["truth_catheter_x_mm"]).abs()
    assert 0.0 < off.max() < 1.5
    lead = a["truth_catheter_length_mm"] - a["truth_sheath_length_mm"]
    assert lead.max() > 1.5


def test_off_profiles_give_the_same_cycles_as_no_profiles(tmp_path, switching):
    off = tmp_path / "off.yaml"
    off.write_text("stall: {probability: 0}\nsetback: {mean: 0 mm}\nspread: {friction_cv: 0}\n"
                   "observer: {noise: 0 mm, dropout: 0}\n")
    plain = _short_run(tmp_path / "plain.csv", switching, seed=0, perturbations=None, cycles=10)
    explicit = _short_run(tmp_path / "off.csv", switching, seed=0, perturbations=load_perturbations(off),
                          cycles=10)
    pd.testing.assert_frame_equal(plain, explicit)


def test_twin_command_draws_the_perturbed_growth_trace(tmp_path, capsys):
    pert = tmp_path / "setback.yaml"
    pert.write_text("setback: {mean: 2 mm, spread: 0 mm}\n")
    figure = tmp_path / "trace.png"
    assert main(["twin", "--cycles", "8", "--every", "8", "--pull-mm", "0", "--perturbations",
                 str(pert), "--figure", str(figure)]) == 0
    out = capsys.readouterr().out
    assert "perturbations: setback" in out and figure.stat().st_size > 0
    stats = re.search(r"trace: ([\d.]+) mm of sheath per growth cycle, mean set-back ([\d.]+) mm", out)
    # the first zig-zags are cut short at zero length; later ones set back the full 2 mm
    assert 1.0 < float(stats[2]) <= 2.0 and float(stats[1]) > 0.0


def test_growth_trace_figure_draws_the_stalls():
    t = np.arange(1, 41) * 0.05
    trace = pd.DataFrame({"t_s": t, "pressure_kpa_gauge": np.where(t <= 1.0, 34.0, 4.0),
                          "sheath_length_mm": np.minimum(t, 1.0) * 3.0 - np.clip(t - 1.0, 0, 0.5) * 4,
                          "catheter_length_mm": np.minimum(t, 1.0), "channel_travel_mm": 1.0,
                          "growth_stall": t < 0.3})
    fig = fig_growth_trace({"a": trace})
    ax = fig.axes[0]
    assert len(ax.lines) == 2 and len(ax.collections) == 1          # sheath, catheter, stall band
    stats = growth_trace_stats(trace, 12.0)
    assert stats["cycles"] == 1
    np.testing.assert_allclose(stats["mean_setback_mm"], 2.0, atol=1e-12)
    np.testing.assert_allclose(stats["stalled_s"], 0.25, atol=1e-12)
