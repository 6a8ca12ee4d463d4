"""Hardware layer without a bus: wire formats against the e-manual, control tables, rig config, duty-cycle plans and their limits."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from dynamixel_sdk import Protocol2PacketHandler
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from mammobot_oc.hardware import (MX64_P1, MX64_P2, AxisAngles, Command, CommandRefused, RigConfig,
                                  decode_error, load_rig_config, net_insert_per_cycle_m, plan_cycle)
from mammobot_oc.hardware.protocol import PacketParser, checksum_p1, crc16, encode_packet, stuff, unstuff
from mammobot_oc.params import ParamError

REPO = Path(__file__).resolve().parents[1]
DEG = math.pi / 180
#: one full growth cycle of the default drives and duty cycle (m)
FULL = net_insert_per_cycle_m(RigConfig())

# Example packets printed in the ROBOTIS e-manual (Protocol 1.0 and 2.0 pages).
P1_VECTORS = ["FF FF 01 04 02 2B 01 CC",                 # READ internal temperature of ID 1
              "FF FF 01 03 00 20 DB",                    # its status packet (32 deg C)
              "FF FF FE 04 03 03 01 F6",                 # WRITE ID 1 to every device
              "FF FF 01 02 01 FB",                       # PING ID 1
              "FF FF FE 18 83 1E 04 00 10 00 50 01 01 20 02 60 03 02 30 00 70 01 03 20 02 80 03 12"]
P2_VECTORS = ["FF FF FD 00 01 03 00 01 19 4E",           # PING ID 1
              "FF FF FD 00 01 07 00 55 00 06 04 26 65 5D",  # its status packet
              "FF FF FD 00 01 07 00 02 84 00 04 00 1D 15",  # READ present position
              "FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89",  # WRITE goal position 512
              "FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA",  # SYNC_READ IDs 1, 2
              "FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87"]  # SYNC_WRITE


def _bytes(text):
    return bytes.fromhex(text.replace(" ", ""))


@pytest.mark.parametrize("vector", P1_VECTORS)
def test_protocol1_checksum_matches_emanual(vector):
    packet = _bytes(vector)
    assert checksum_p1(packet[2:-1]) == packet[-1]


@pytest.mark.parametrize("vector", P2_VECTORS)
def test_protocol2_crc_matches_emanual_and_sdk(vector):
    packet = _bytes(vector)
    expected = packet[-2] | packet[-1] << 8
    assert crc16(packet[:-2]) == expected
    assert Protocol2PacketHandler().updateCRC(0, list(packet[:-2]), len(packet) - 2) == expected


def test_encoded_packets_reproduce_emanual_vectors():
    assert encode_packet(1.0, 1, 0x02, bytes([0x2B, 0x01])) == _bytes(P1_VECTORS[0])
    assert encode_packet(2.0, 1, 0x03, bytes([0x74, 0, 0, 2, 0, 0])) == _bytes(P2_VECTORS[3])
    assert encode_packet(2.0, 1, 0x00, bytes([0x06, 0x04, 0x26]), status=True) == _bytes(P2_VECTORS[1])


def test_stuffing_round_trip_and_example():
    payload = bytes([0x03, 0x74, 0x00, 0xFF, 0xFF, 0xFD, 0xFF])
    stuffed = stuff(payload)
    assert stuffed == bytes([0x03, 0x74, 0x00, 0xFF, 0xFF, 0xFD, 0xFD, 0xFF])
    assert unstuff(stuffed) == payload


def test_parser_accepts_stuffed_and_unstuffed_and_skips_garbage():
    params = bytes([0x74, 0x00, 0xFF, 0xFF, 0xFD, 0xFF])     # goal -131073 contains FF FF FD
    stuffed = encode_packet(2.0, 1, 0x03, params)
    # what dynamixel-sdk 4.1 sends: unstuffed, CRC over the unstuffed bytes
    length = len(params) + 3
    head = bytes([0xFF, 0xFF, 0xFD, 0x00, 1, length, 0, 0x03]) + params
    crc = crc16(head)
    unstuffed = head + bytes([crc & 0xFF, crc >> 8])
    parser = PacketParser(2.0)
    packets = parser.feed(b"\x00\xff\x13" + stuffed + b"\xfd" + unstuffed[:5])
    packets += parser.feed(unstuffed[5:])
    assert [p.params for p in packets] == [params, params]
    assert all(p.valid for p in packets)
    bad = bytearray(encode_packet(1.0, 3, 0x02, bytes([36, 2])))
    bad[-1] ^= 1
    (p1,) = PacketParser(1.0).feed(bytes(bad))
    assert not p1.valid and p1.id == 3


def test_error_bits_decoded():
    assert decode_error(1.0, 32 | 2) == ["angle limit error: goal position outside the CW/CCW angle limits",
                                         "overload error: the current load cannot be controlled by the set torque"]
    meanings = decode_error(2.0, 0x80, hardware_status=32)
    assert "overload" in meanings[0]
    assert "access error" in decode_error(2.0, 7)[0]


def test_signed_registers():
    reg = MX64_P2["present_position"]
    assert reg.from_raw(reg.to_raw(-131073)) == -131073
    assert reg.to_raw(-1) == 0xFFFFFFFF
    reg1 = MX64_P1["goal_position"]
    assert reg1.from_raw(0xEC78) == -5000
    assert MX64_P1.span("goal_position", "moving") == (30, 17)
    assert MX64_P2.span("goal_position", "present_position") == (116, 20)


# ---------------------------------------------------------------------- configuration
def test_shipped_rig_yaml_is_the_defaults():
    loaded = load_rig_config(REPO / "hardware" / "rig.yaml")
    assert loaded == RigConfig()


def test_rig_config_errors_name_the_key(tmp_path):
    path = tmp_path / "rig.yaml"
    path.write_text("bus:\n  baudrate: 57600\n")
    with pytest.raises(ParamError, match="baudrate"):
        load_rig_config(path)
    path.write_text("tendon:\n  id: 1\n")
    with pytest.raises(ParamError, match="tendon.id = 1 is also insert.id"):
        load_rig_config(path)
    path.write_text("bus:\n  protocol: 1\ninsert:\n  max_angle: 3000 deg\n")
    with pytest.raises(ParamError, match="multi-turn range"):
        load_rig_config(path)
    # a read-back slower than the bridge's timeout would trip it in normal operation
    path.write_text("safety:\n  poll_interval: 300 ms\n")
    with pytest.raises(ParamError, match=r"rig\.yaml.*bridge_watchdog = 500 ms must be longer than twice"):
        load_rig_config(path)
    path.write_text("pressure:\n  bridge_watchdog: 50 ms\n")
    with pytest.raises(ParamError, match="50 ms between commands"):
        load_rig_config(path)
    path.write_text("pressure:\n  bridge_watchdog: 0 ms\nsafety:\n  poll_interval: 300 ms\n")
    assert load_rig_config(path).pressure.bridge_watchdog == 0.0        # off: nothing to trip


def test_axis_tick_conversion_round_trip():
    ax = RigConfig().insert.replace(direction=-1, zero_offset=100 * DEG)
    for angle in (0.0, 0.3, -0.1):
        # one tick is 0.088 deg: half a tick is the rounding bound
        np.testing.assert_allclose(ax.from_ticks(ax.to_ticks(angle)), angle, atol=math.pi / 4096)


@pytest.mark.parametrize("direction", [1, -1])
def test_goal_ticks_never_round_past_a_limit(direction):
    # 20 deg is 227.56 ticks and -5 deg is -56.89 from the zero pose (here 100 ticks): plain
    # rounding lands 0.04 deg beyond each
    ax = RigConfig().tendon.replace(direction=direction, zero_offset=100 * 2 * math.pi / 4096,
                                    min_angle=-5 * DEG, max_angle=20 * DEG)
    for limit in (ax.min_angle, ax.max_angle):
        assert not ax.min_angle <= ax.from_ticks(ax.to_ticks(limit)) <= ax.max_angle
        assert ax.min_angle <= ax.from_ticks(ax.goal_ticks(limit)) <= ax.max_angle
        assert abs(ax.goal_ticks(limit) - ax.to_ticks(limit)) == 1
    for angle in (0.0, 7 * DEG, 19.9 * DEG):          # away from the limits: plain rounding
        assert ax.goal_ticks(angle) == ax.to_ticks(angle)


# ---------------------------------------------------------------------- duty-cycle plans
def _short(config=None, **safety):
    config = config or RigConfig()
    return config.replace(duty_cycle=config.duty_cycle.replace(t1=0.05, t2=0.05),
                          safety=config.safety.replace(**safety))


def test_growth_cycle_steps_are_the_papers():
    rig = RigConfig()
    plan = plan_cycle(Command("grow", FULL), AxisAngles(), rig)    # a large request: a full cycle
    high, low = plan.phases
    assert (high.name, low.name) == ("grow-high", "grow-low")
    assert (high.pressure_abs, low.pressure_abs) == (135e3, 105e3)
    assert (high.duration, low.duration) == (1.0, 1.0)
    # exact: the steps are config values added to zero
    np.testing.assert_allclose([high.goals.insert, high.goals.channel, low.goals.insert, low.goals.channel],
                               [20 * DEG, 10 * DEG, 5 * DEG, 10 * DEG], rtol=1e-12)
    np.testing.assert_allclose(net_insert_per_cycle_m(rig), 5 * DEG * 0.010, rtol=1e-12)


def test_retraction_mirrors_and_small_requests_scale():
    rig = RigConfig()
    start = AxisAngles(insert=100 * DEG, channel=200 * DEG)
    high, low = plan_cycle(Command("grow", -FULL), start, rig).phases
    np.testing.assert_allclose([high.goals.insert, high.goals.channel, low.goals.insert],
                               [80 * DEG, 190 * DEG, 95 * DEG], rtol=1e-12)
    half = net_insert_per_cycle_m(rig) / 2
    high, low = plan_cycle(Command("grow", half), AxisAngles(), rig).phases
    np.testing.assert_allclose([high.goals.insert, high.goals.channel, low.goals.insert],
                               [10 * DEG, 5 * DEG, 2.5 * DEG], rtol=1e-12)


def test_a_growth_cycle_clipped_by_the_channel_says_so():
    # the catheter far from its end, the active channel a few degrees from its own: the cycle is
    # scaled to what the channel has left, and the note gives both axes' angles and ranges
    rig = RigConfig()
    chan = rig.channel.max_angle
    start = AxisAngles(insert=300 * DEG, channel=chan - 5 * DEG)
    plan = plan_cycle(Command("grow", FULL), start, rig)
    assert plan.saturated == ("insert",)
    np.testing.assert_allclose(plan.phases[0].goals.channel, chan, rtol=1e-12)
    (note,) = [n for n in plan.notes if "beyond their limits" in n]
    assert "insert 300.00 deg" in note and f"channel {math.degrees(chan) - 5:.2f} deg" in note
    assert "cycle scaled to 0.500" in note


def test_tendon_moves_in_the_phase_asked_and_steering_only():
    rig = RigConfig()
    pull = 1e-3
    high, low = plan_cycle(Command("grow", FULL, tendon_m=pull, tendon_phase="high"), AxisAngles(), rig).phases
    np.testing.assert_allclose([high.goals.tendon, low.goals.tendon], [pull / 0.003] * 2, rtol=1e-12)
    high, low = plan_cycle(Command("grow", FULL, tendon_m=pull), AxisAngles(), rig).phases
    np.testing.assert_allclose([high.goals.tendon, low.goals.tendon], [0.0, pull / 0.003], rtol=1e-12)
    (steer,) = plan_cycle(Command("steer", tendon_m=pull, roll_rad=0.1), AxisAngles(), rig).phases
    assert (steer.name, steer.pressure_abs, steer.duration) == ("steer", 105e3, 1.0)
    np.testing.assert_allclose([steer.goals.tendon, steer.goals.roll, steer.goals.insert],
                               [pull / 0.003, 0.1, 0.0], rtol=1e-12)


def test_limits_clip_with_reason_or_refuse(caplog):
    rig = RigConfig()
    near_max = AxisAngles(insert=rig.insert.max_angle - 5 * DEG, tendon=rig.tendon.max_angle - 10 * DEG)
    with caplog.at_level("WARNING"):
        plan = plan_cycle(Command("grow", FULL, tendon_m=1e-3), near_max, rig)
    assert any("scaled" in n for n in plan.notes) and any("tendon goal" in n for n in plan.notes)
    assert plan.saturated == ("tendon", "insert")
    assert "command clipped" in caplog.text
    assert max(p.goals.insert for p in plan.phases) <= rig.insert.max_angle
    assert plan.phases[-1].goals.tendon == rig.tendon.max_angle
    # more than the spool turns in one phase: clipped to that, flagged
    plan = plan_cycle(Command("steer", tendon_m=1.0), AxisAngles(), rig)
    assert plan.saturated == ("tendon",) and "more than the servo travels" in plan.notes[0]
    refusing = _short(limit_policy="refuse")
    with pytest.raises(CommandRefused, match="tendon"):
        plan_cycle(Command("steer", tendon_m=1.0), AxisAngles(), refusing)


def test_non_finite_commands_are_rejected():
    with pytest.raises(ValueError, match="insert_m"):
        Command("grow", insert_m=float("nan"))
    with pytest.raises(ValueError, match="tendon_phase"):
        Command(tendon_phase="middle")


def _commands_of(insert, tendon, roll):
    """Valid commands of every mode, with the given ranges of relative motion."""
    phase = st.sampled_from(["high", "low"])
    nonzero = insert.filter(lambda v: v != 0.0)
    return st.one_of(
        st.builds(Command, mode=st.just("grow"), insert_m=nonzero, tendon_m=tendon, roll_rad=roll,
                  tendon_phase=phase),
        st.builds(Command, mode=st.just("align"), insert_m=insert, tendon_m=tendon, roll_rad=roll),
        st.builds(Command, mode=st.just("steer"), tendon_m=tendon, roll_rad=roll),
        st.just(Command()))


_commands = _commands_of(st.floats(-0.05, 0.05, allow_nan=False), st.floats(-0.02, 0.02, allow_nan=False),
                         st.floats(-4.0, 4.0, allow_nan=False))


@settings(max_examples=200, deadline=None)
@given(st.lists(_commands, min_size=1, max_size=40), st.sampled_from(["clip", "refuse"]))
def test_no_command_sequence_exceeds_the_limits(commands, policy):
    rig = _short(limit_policy=policy)
    goals = AxisAngles()
    for command in commands:
        try:
            plan = plan_cycle(command, goals, rig)
        except CommandRefused:
            continue
        # the channel stops the catheter at the base: no cycle ends below the zero pose (1e-12 rad: rounding)
        assert plan.phases[-1].goals.insert >= -1e-12
        for phase in plan.phases:
            assert phase.pressure_abs is None or phase.pressure_abs <= rig.duty_cycle.p_max_abs
            for axis in ("insert", "tendon", "channel", "roll"):
                ax = rig.axis(axis)
                # 1e-12 rad: float rounding of the scaled steps
                assert ax.min_angle - 1e-12 <= getattr(phase.goals, axis) <= ax.max_angle + 1e-12
        goals = plan.phases[-1].goals


# ---------------------------------------------------------------------- structure
def test_only_one_module_imports_the_sdk():
    package = REPO / "mammobot_oc"
    importers = sorted(str(p.relative_to(package)) for p in package.rglob("*.py")
                       if "import dynamixel_sdk" in p.read_text() or "from dynamixel_sdk" in p.read_text())
    assert importers == ["hardware/dxl_bus.py"]


def test_executors_follow_the_protocol_and_construct_without_side_effects():
    from mammobot_oc.hardware import DynamixelExecutor, Executor
    from mammobot_oc.rig import SimExecutor
    rig = RigConfig().replace(bus=RigConfig().bus.replace(port="/dev/no-such-port"))
    for executor in (DynamixelExecutor(rig), SimExecutor(rig)):     # nothing opened yet
        assert isinstance(executor, Executor)
        assert executor.state == "closed"


# ---------------------------------------------------------------------- parser resynchronisation
_instructions = st.builds(lambda i, inst, prm: (i, inst, bytes(prm)), st.integers(0, 252),
                          st.integers(0, 0xFF).filter(lambda c: c != 0x55), st.binary(max_size=24))


def _packets(protocol, specs):
    return [encode_packet(protocol, i, inst, prm) for i, inst, prm in specs]


def _chunks(data, cuts):
    cuts = sorted({c % (len(data) + 1) for c in cuts})
    return [data[a:b] for a, b in zip([0] + cuts, cuts + [len(data)])]


@pytest.mark.parametrize("protocol", [1.0, 2.0])
@settings(max_examples=300, deadline=None)
@given(garbage=st.binary(max_size=40), stray_length=st.integers(0, 0xFFFF), specs=st.lists(_instructions, min_size=1, max_size=4),
       cuts=st.lists(st.integers(0, 400), max_size=6))
def test_parser_finds_every_packet_after_garbage_and_stray_headers(protocol, garbage, stray_length, specs, cuts):
    # garbage, then a stray header with any length field, then valid packets, fed in any chunks:
    # every valid packet comes out, in order (the firmware resynchronises on the next header)
    if protocol == 1.0:
        stray = b"\xff\xff\x01" + bytes([stray_length & 0xFF])
    else:
        stray = b"\xff\xff\xfd\x00\x01" + stray_length.to_bytes(2, "little")
    wanted = _packets(protocol, specs)
    parser = PacketParser(protocol)
    got = []
    for chunk in _chunks(garbage + stray + b"".join(wanted), cuts):
        got += parser.feed(chunk)
        assert parser.pending() <= parser.max_packet         # never a 65 542-byte wait
    valid = [p.raw for p in got if p.valid]
    # a packet made by chance inside the garbage may come out too (the firmware cannot tell
    # either); the wanted ones come out in order, none lost
    extra = [raw for raw in valid if raw not in wanted]
    assume(not any(raw in b"".join(wanted) for raw in extra))
    it = iter(valid)
    assert all(any(raw == w for raw in it) for w in wanted), (valid, wanted)


@pytest.mark.parametrize("protocol", [1.0, 2.0])
@settings(max_examples=300, deadline=None)
@given(noise=st.binary(max_size=300), spec=_instructions)
def test_parser_is_never_deaf_after_a_quiet_bus(protocol, noise, spec):
    # whatever stray bytes came before, once the bus has been quiet the next packet is heard
    parser = PacketParser(protocol)
    parser.feed(noise)
    parser.expire()
    (packet,) = _packets(protocol, [spec])
    assert [(p.raw, p.valid) for p in parser.feed(packet)] == [(packet, True)]


def test_parser_drops_an_oversized_header_at_once():
    # issue 14: 7 stray bytes with a length field of 65 535 used to hold the parser for 65 542
    # bytes; it is dropped as soon as its length is seen, and the next packet is parsed
    parser = PacketParser(2.0)
    ping = encode_packet(2.0, 1, 0x01)
    assert parser.feed(b"\xff\xff\xfd\x00\x01\xff\xff") == []
    assert parser.pending() < 7
    assert [p.raw for p in parser.feed(ping)] == [ping]
    # a stray header whose length is within the limit is given up when a valid packet arrives
    parser = PacketParser(2.0)
    assert parser.feed(b"\xff\xff\xfd\x00\x01\x00\x02") == []
    assert [p.raw for p in parser.feed(ping)] == [ping]
