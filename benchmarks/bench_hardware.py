"""Benchmark: one control cycle's bus traffic through dynamixel-sdk and the pty emulator.

One round trip = what the Dynamixel executor sends at the start of a duty-cycle phase plus one
read-back: the pressure set-point (WRITE with status), the four goals (one SYNC_WRITE), the four
servos' goal/position/moving block (SYNC_READ on Protocol 2.0, BULK_READ on 1.0) and the pressure
device's reading. The emulator charges the real wire time of every byte (10 bits per byte) at the
baud rate, and the servos' return delay is 0 (as the rig configuration sets it).

Baseline, measured in the same run: the same traffic with the emulator answering at once (no wire
time), i.e. the software cost of SDK + pty + emulator. The ideal is the bytes' wire time alone.

    .venv/bin/python benchmarks/bench_hardware.py [--n 300]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from mammobot_oc.hardware import (AxisAngles, DynamixelExecutor, EmulatorProcess, RigConfig,
                                  emulator_config_for)
from mammobot_oc.hardware.control_table import pressure_table, servo_table
from mammobot_oc.hardware.protocol import (BROADCAST_ID, INST_BULK_READ, INST_SYNC_READ,
                                           INST_SYNC_WRITE, INST_WRITE, encode_packet)


def wire_bytes(protocol: float, n_servos: int = 4) -> int:
    """Bytes on the wire for one round trip (instruction and status packets)."""
    t, pt = servo_table(protocol), pressure_table(protocol)
    p1 = protocol == 1.0
    addr = (lambda a: bytes([a])) if p1 else (lambda a: a.to_bytes(2, "little"))
    size = (lambda n: bytes([n])) if p1 else (lambda n: n.to_bytes(2, "little"))
    total = 0
    # pressure WRITE + status
    total += len(encode_packet(protocol, 20, INST_WRITE, addr(pt["goal_pressure"].address) + b"\0\0"))
    total += len(encode_packet(protocol, 20, 0, b"", status=True))
    # SYNC_WRITE of the goals (no status)
    g = t["goal_position"]
    body = b"".join(bytes([i]) + bytes(g.size) for i in range(1, n_servos + 1))
    total += len(encode_packet(protocol, BROADCAST_ID, INST_SYNC_WRITE, addr(g.address) + size(g.size) + body))
    # group read of the servo state block + one status per servo
    for table, ids in ((t, list(range(1, n_servos + 1))), (pt, [20])):
        start, length = table.span(*table.state_block)
        if p1:
            params = b"\0" + b"".join(bytes([length, i, start]) for i in ids)
            total += len(encode_packet(protocol, BROADCAST_ID, INST_BULK_READ, params))
        else:
            total += len(encode_packet(protocol, BROADCAST_ID, INST_SYNC_READ,
                                       addr(start) + size(length) + bytes(ids)))
        total += len(ids) * len(encode_packet(protocol, ids[0], 0, bytes(length), status=True))
    return total


def measure(protocol: int, baud: int, wire_time: bool, n: int) -> np.ndarray:
    rig = RigConfig()
    rig = rig.replace(bus=rig.bus.replace(protocol=protocol, baud=baud),
                      safety=rig.safety.replace(watchdog_timeout=600.0))
    with EmulatorProcess(emulator_config_for(rig, wire_time=wire_time)) as emu, \
            DynamixelExecutor(rig, port=emu.port) as ex:
        table = ex.table
        ids = ex.ids
        samples = []
        for k in range(n + 10):
            goals = AxisAngles(insert=0.01 * (k % 7), tendon=0.01 * (k % 5))
            ticks = {rig.axis(a).id: rig.axis(a).to_ticks(getattr(goals, a)) for a in ex.axes}
            t0 = time.perf_counter()
            with ex.bus.lock:          # keep the idle heartbeat out of the measured window
                ex.regulator.set_pressure(105e3 if k % 2 else 135e3)
                ex.bus.sync_write(table["goal_position"], ticks)
                ex.bus.read_block(ids, table, *table.state_block)
                ex.regulator.read()
            samples.append(time.perf_counter() - t0)
        return np.array(samples[10:])           # the first 10 warm up caches and the pty


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=300, help="round trips per configuration")
    args = parser.parse_args()
    print(f"one cycle's command + read-back round trip, {args.n} samples each (ms); "
          f"load average at start {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    print(f"{'protocol':>8} {'baud':>8} {'wire B':>6} {'ideal':>7} {'min':>7} {'median':>7} {'p95':>7} "
          f"{'base med':>8} {'base p95':>8} {'med/ideal':>9} {'med/base':>8}")
    for protocol in (1, 2):
        for baud in (57600, 1_000_000):
            nbytes = wire_bytes(float(protocol))
            ideal = nbytes * 10 / baud * 1e3
            timed = measure(protocol, baud, True, args.n) * 1e3
            base = measure(protocol, baud, False, args.n) * 1e3
            med, p95 = np.median(timed), np.percentile(timed, 95)
            bmed, bp95 = np.median(base), np.percentile(base, 95)
            print(f"{protocol:>8} {baud:>8} {nbytes:>6} {ideal:7.2f} {timed.min():7.2f} {med:7.2f} {p95:7.2f} "
                  f"{bmed:8.2f} {bp95:8.2f} {med / ideal:9.2f} {med / bmed:8.2f}", flush=True)
    print("ideal: wire time of the bytes alone; base: same traffic, emulator answering at once")
    print(f"load average at end {os.getloadavg()[0]:.2f} (the host busy-waits and the emulator "
          "spins the last 0.5 ms before each reply: other load on the cores shows up in p95)")


if __name__ == "__main__":
    main()
