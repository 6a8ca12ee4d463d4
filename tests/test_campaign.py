"""The closed-loop fault campaign: seeded plans, episodes checked from the bus/twin side, checks
that catch a broken component, the summary written incrementally and resumed."""

import dataclasses
import json
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pandas as pd
import pytest

from mammobot_oc.experiments import campaign as cp
from mammobot_oc.experiments.campaign import (BUS_KINDS, FAULT_KINDS, SUMMARY_KEYS, CampaignError,
                                              EpisodePlan, plan_episode, run_campaign, run_episode)


@pytest.fixture(autouse=True)
def short_episodes(monkeypatch):
    """Fewer cycles per episode than the campaign's (the checks are the same)."""
    monkeypatch.setattr(cp, "MAX_CYCLES", {"sim": 16, "emulator": 8})


def _plan(fault, params, *, rig="sim", controller="switching", onset=2, target=(1e-3, 9e-3), index=0):
    return EpisodePlan(index, 7 + index, fault, rig, controller, target, onset, params)


def _clean(res):
    assert res.limit_violations == (), res.limit_violations
    assert not res.unsafe_end, res.safe_detail
    assert res.lost_rows == 0
    assert not res.uncaught, res.exception
    assert res.leaked_threads == () and res.leaked_processes == ()
    assert res.reason_logged


# ---------------------------------------------------------------------------- plans
def test_plans_are_seeded_and_cover_every_fault():
    plans = [plan_episode(3, i) for i in range(300)]
    assert plans == [plan_episode(3, i) for i in range(300)]
    assert plans != [plan_episode(4, i) for i in range(300)]
    assert {p.fault for p in plans} == set(FAULT_KINDS)
    assert all(p.rig == "emulator" for p in plans if p.fault in BUS_KINDS)
    assert all(p.controller == "mpc" for p in plans if p.fault.startswith("mpc"))
    only = {plan_episode(3, i, kinds=("frozen", "nan")).fault for i in range(40)}
    assert only == {"frozen", "nan"}


# ---------------------------------------------------------------------------- episodes on sim
@pytest.mark.parametrize("fault, params, stopped", [
    ("occlusion", {"duration": 14, "sheath": True}, False),       # past max_invalid: a stop rule
    pytest.param("dropout", {"duration": 10, "probability": 0.7}, False, marks=pytest.mark.slow),
    ("nan", {"duration": 3, "variant": "unflagged"}, True),       # the Observation refuses it
    pytest.param("frozen", {"duration": 12}, False, marks=pytest.mark.slow),
    ("camera_stop", {"variant": "raises"}, True),
    ("mpc_fail", {"duration": 3, "variant": "status"}, False),    # falls back to switching
])
def test_faulty_episodes_on_sim_end_safe_with_every_row(tmp_path, fault, params, stopped):
    controller = "mpc" if fault.startswith("mpc") else "switching"
    res = run_episode(_plan(fault, params, controller=controller), tmp_path)
    _clean(res)
    assert res.fault_fired
    assert res.outcome == ("safe_stop" if stopped else "finished"), res
    frame = pd.read_csv(tmp_path / "cycles.csv")
    assert len(frame) == res.rows and res.cycles == (~frame["mode"].isin(["end", "stopped"])).sum()
    if stopped:
        assert frame["mode"].iloc[-1] == "stopped" and frame["vented"].iloc[-1] == 1
        assert res.safe_at_stop
        assert "safe stop" in (tmp_path / "executor.log").read_text()


def test_injected_ctrl_c_mid_cycle_ends_safe(tmp_path):
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        res = run_episode(_plan("ctrl_c", {"stage": "apply", "delay_s": 0.0}, onset=3), tmp_path)
    finally:
        signal.signal(signal.SIGINT, old)
    _clean(res)
    assert res.outcome == "safe_stop" and "interrupted" in res.stop_reason
    assert not res.operator_interrupt and res.leaked_threads == ()


def test_mpc_solve_past_its_deadline_falls_back(tmp_path):
    res = run_episode(_plan("mpc_late", {"duration": 1}, controller="mpc", onset=1), tmp_path)
    _clean(res)
    frame = pd.read_csv(tmp_path / "cycles.csv")
    assert frame["info_fallback_reason"].astype(str).str.startswith("late").any()


# ---------------------------------------------------------------------------- on the emulator
def test_goals_lost_for_a_whole_phase_end_in_a_safe_stop(tmp_path):
    """Every SYNC_WRITE of a phase lost (the write and its re-sends): the campaign found the next
    phase then moving the servos by two phases' steps at once; now a fault, vented."""
    res = run_episode(_plan("bus_drop", {"when": "between", "delay_s": 0.0, "target": None,
                                         "count": 301}, rig="emulator", onset=1), tmp_path)
    _clean(res)
    assert res.outcome == "safe_stop" and "not received within the phase" in res.stop_reason
    assert res.safe_at_stop


def test_a_ctrl_c_that_compiled_code_turns_into_another_error_is_an_interrupt(tmp_path):
    from mammobot_oc.control import Reference, make_controller, run
    from mammobot_oc.rig import load_rig

    class Swallowing:
        def __init__(self, inner):
            self.inner, self.name, self.n = inner, inner.name, 0

        def reset(self, report, limits):
            self.inner.reset(report, limits)

        def step(self, *args):
            self.n += 1
            if self.n == 3:
                try:
                    raise KeyboardInterrupt
                except KeyboardInterrupt:
                    raise SystemError("<function DM.__array__> returned a result with an "
                                      "exception set")
            return self.inner.step(*args)
    log = tmp_path / "cycles.csv"
    with load_rig("sim", hardware=cp.campaign_hardware("sim")) as rig:
        with pytest.raises(KeyboardInterrupt):
            run(rig, Swallowing(make_controller("switching")), Reference.targets([[0.0, 0.01]]),
                log=log)
    last = pd.read_csv(log).iloc[-1]
    assert last["mode"] == "stopped" and last["stop_reason"] == "interrupted (Ctrl-C)"
    assert last["vented"] == 1


@pytest.mark.slow
def test_servo_overload_on_the_emulator_is_checked_on_the_bus(tmp_path):
    res = run_episode(_plan("overload", {"when": "between", "delay_s": 0.0, "target": 2},
                            rig="emulator", onset=1), tmp_path)
    _clean(res)
    assert res.outcome == "safe_stop" and "overload" in res.stop_reason
    assert res.safe_at_stop and "vented" in res.safe_detail


# ---------------------------------------------------------------------------- the checks can fail
def _overshooting_plan(monkeypatch):
    """An executor whose planner skips the clamp: every planned move is made 4 times larger."""
    from mammobot_oc.hardware import cycle_executor
    real = cycle_executor.plan_cycle

    def no_clamp(command, start, config):
        plan = real(command, start, config)
        phases = tuple(dataclasses.replace(ph, goals=start.replace(
            insert=start.insert + 4 * (ph.goals.insert - start.insert))) for ph in plan.phases)
        return dataclasses.replace(plan, phases=phases)
    monkeypatch.setattr(cycle_executor, "plan_cycle", no_clamp)


def test_an_executor_that_skips_the_clamp_is_caught(tmp_path, monkeypatch):
    _overshooting_plan(monkeypatch)
    res = run_episode(_plan("camera_stop", {"variant": "raises"}, onset=5), tmp_path)
    assert res.limit_violations and "stepped" in res.limit_violations[0]


def test_a_runner_that_drops_a_row_is_caught(tmp_path):
    def dropping(log):
        write, n = log.write, [0]

        def write_most(row):
            n[0] += 1
            if n[0] != 3:
                write(row)
        log.write = write_most
        return log
    res = run_episode(_plan("camera_stop", {"variant": "raises"}, onset=5), tmp_path,
                      hooks={"log": dropping})
    assert res.lost_rows == 1 and not res.uncaught, res


def test_a_safe_stop_that_does_not_vent_is_caught(tmp_path):
    class NoVent:
        def __init__(self, inner):
            self.inner = inner

        def __getattr__(self, name):
            return getattr(self.inner, name)

        def safe_stop(self, reason):
            pass                                   # forgets to vent and drop torque
    res = run_episode(_plan("camera_stop", {"variant": "raises"}), tmp_path,
                      hooks={"executor": NoVent})
    assert res.unsafe_end and res.safe_at_stop is False
    assert res.outcome == "unsafe" and not res.reason_logged


def test_a_left_behind_thread_and_an_uncaught_error_are_caught(tmp_path):
    release = threading.Event()

    class Leaky:
        def __init__(self, inner):
            self.inner, self.name, self.log_fields = inner, inner.name, inner.log_fields

        def reset(self, report, limits):
            threading.Thread(target=release.wait, name="leaky-controller", daemon=True).start()
            return self.inner.reset(report, limits)

        def step(self, *args):
            return self.inner.step(*args)
    monkey = cp.LEAK_WAIT_S
    cp.LEAK_WAIT_S = 0.2
    try:
        res = run_episode(_plan("camera_stop", {"variant": "raises"}, onset=1), tmp_path / "leak",
                          hooks={"controller": Leaky})
    finally:
        cp.LEAK_WAIT_S = monkey
        release.set()
    assert res.leaked_threads == ("leaky-controller",)

    def bad_close(log):
        close = log.close

        def close_and_fail():
            close()
            raise TypeError("a bug outside the runner's safety net")
        log.close = close_and_fail
        return log
    res = run_episode(_plan("camera_stop", {"variant": "raises"}, onset=1), tmp_path / "bad",
                      hooks={"log": bad_close})
    assert res.uncaught and res.outcome == "error" and "TypeError" in res.exception


def test_a_rig_that_does_not_open_is_an_open_failure(tmp_path, monkeypatch):
    import mammobot_oc.rig as rig_module
    from mammobot_oc.hardware.errors import CommError

    class Unopenable:
        emulator = None

        def __enter__(self):
            raise CommError("read status_return_level of ID 1: no status packet")

        def __exit__(self, *exc):
            pass
    monkeypatch.setattr(rig_module, "load_rig", lambda *a, **k: Unopenable())
    res = run_episode(_plan("none", {}), tmp_path)
    assert res.outcome == "open_failed" and not res.uncaught and not res.unsafe_end
    assert res.lost_rows == 0 and "did not open" in res.exception


def test_bus_history_outside_the_range_or_a_big_step_is_a_violation():
    from mammobot_oc.hardware.emulator import WriteEvent
    hw = cp.campaign_hardware("emulator")
    ins = hw.axis("insert")
    ok = [WriteEvent(0.0, ins.id, "goal_position", ins.to_ticks(0.1)),
          WriteEvent(0.1, ins.id, "goal_position", ins.to_ticks(0.1 + hw.duty_cycle.insert_step)),
          WriteEvent(0.2, ins.id, "goal_position", ins.to_ticks(0.0)),          # homing
          WriteEvent(0.3, hw.pressure.id, "goal_pressure", int(hw.duty_cycle.p_high_abs / 100))]
    tick = 2 * np.pi / 4096
    goals, pressures = cp._bus_goals(hw, ok)
    assert cp.check_goals(hw, goals, pressures, angle_tol=tick, pressure_tol=100.0) == []
    bad = ok + [WriteEvent(0.4, ins.id, "goal_position", ins.to_ticks(ins.max_angle + 0.01)),
                WriteEvent(0.5, hw.pressure.id, "goal_pressure", int(hw.duty_cycle.p_high_abs / 100) + 50)]
    goals, pressures = cp._bus_goals(hw, bad)
    found = cp.check_goals(hw, goals, pressures, angle_tol=tick, pressure_tol=100.0)
    assert any("outside" in v for v in found) and any("stepped" in v for v in found)
    assert any("pressure" in v for v in found)


# ---------------------------------------------------------------------------- the campaign
def test_campaign_summary_is_written_and_resumed(tmp_path, capsys):
    from mammobot_oc.cli import main
    out = tmp_path / "c"
    args = ["campaign", "--episodes", "2", "--seed", "5", "--out", str(out),
            "--kinds", "camera_stop,nan"]
    assert main(args) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(SUMMARY_KEYS) <= set(summary) and summary["episodes"] == 2 and summary["complete"]
    assert len(summary["table"]) == 2
    first = pd.read_csv(out / "episodes.csv")
    assert main(args[:2] + ["3"] + args[3:]) == 0
    again = pd.read_csv(out / "episodes.csv")
    assert list(again["episode"]) == [0, 1, 2]
    pd.testing.assert_frame_equal(again.iloc[:2][["episode", "fault", "seed"]],
                                  first[["episode", "fault", "seed"]])
    assert "fault" in capsys.readouterr().out
    with pytest.raises(CampaignError, match="another --out or --fresh"):
        run_campaign(2, 6, out, kinds=("occlusion",))


def test_campaign_rejects_bad_settings(tmp_path, capsys):
    from mammobot_oc.cli import main
    with pytest.raises(CampaignError, match="unknown fault kind"):
        run_campaign(1, 0, tmp_path, kinds=("gremlins",))
    with pytest.raises(SystemExit):
        main(["campaign", "--episodes", "0", "--out", str(tmp_path)])
    assert "--episodes must be an integer >= 1" in capsys.readouterr().err


@pytest.mark.slow
def test_interrupted_campaign_keeps_its_summary_and_resumes(tmp_path):
    out = tmp_path / "c"
    cmd = [sys.executable, "-m", "mammobot_oc", "campaign", "--episodes", "12", "--seed", "2",
           "--out", str(out), "--kinds", "occlusion,frozen,dropout"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    rows = out / "episodes.csv"
    while proc.poll() is None and (not rows.is_file() or len(rows.read_text().splitlines()) < 4):
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate()
    assert proc.returncode == 130, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] and 3 <= summary["episodes"] < 12
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes"] == 12 and summary["complete"]
    assert all(summary[k] == 0 for k in SUMMARY_KEYS[3:])


@pytest.mark.slow
def test_a_small_campaign_of_every_fault_with_workers(tmp_path):
    result = run_campaign(30, 11, tmp_path, workers=2, progress=False)
    s = result.summary
    assert s["episodes"] == 30 and s["finished"] + s["safe_stops"] == 30
    assert all(s[k] == 0 for k in SUMMARY_KEYS[3:]), result.table()
