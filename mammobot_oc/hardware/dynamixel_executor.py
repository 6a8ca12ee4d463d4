"""The Dynamixel executor: MX-64AR servos and the pressure device on the OpenCM bridge's bus.

``open()`` pings every configured ID and checks its model number, puts each servo in multi-turn /
extended-position mode (Protocol 1.0: both angle limits 4095; 2.0: operating mode 4, written with
torque off), writes the return delay, status return level 2 and the move speed, takes the present
positions as goals, turns torque on, and sets up the pressure device (maximum, bridge watchdog,
vented). Each phase of a duty cycle is one pressure write and one SYNC_WRITE of the goals; during
the phase the goals, positions and motion flags are read back every ``poll_interval`` with one
group read (SYNC_READ on 2.0, BULK_READ on 1.0), which also verifies the goals (a lost SYNC_WRITE
is re-sent) and surfaces error bits (an overload ends in a safe stop).
"""

from __future__ import annotations

import logging
import math
import time

from ..params import P_ATM_PA
from .config import RigConfig
from .control_table import PRESSURE_PA_PER_COUNT, RAD_PER_TICK, pressure_table, servo_table
from .cycle_executor import CycleExecutor, Reading
from .dxl_bus import DynamixelBus
from .errors import CommError, DeviceError, HardwareError
from .executor import AxisAngles
from .pressure import PressureRegulator

__all__ = ["DynamixelExecutor", "check_rig", "RigCheck"]

log = logging.getLogger(__name__)


class DynamixelExecutor(CycleExecutor):
    """Drive the rig (or the emulator: pass its pty as ``port``) through ``dynamixel-sdk``."""

    def __init__(self, config: RigConfig, *, port: str | None = None, clock=time.monotonic):
        super().__init__(config, clock=clock)
        self.port = port or config.bus.port
        self.table = servo_table(config.bus.protocol_version)
        self.bus = DynamixelBus(self.port, config.bus.baud, config.bus.protocol_version,
                                retries=config.bus.retries)
        self.axes = config.enabled_axes()
        self.ids = [config.axis(a).id for a in self.axes]
        self.regulator = (PressureRegulator(self.bus, config.pressure.id, config.duty_cycle.p_max_abs)
                          if config.pressure.enabled else None)
        self._goal_ticks: dict[int, int] = {}

    # ------------------------------------------------------------------ primitives
    def _open_backend(self) -> AxisAngles:
        bus, table, cfg = self.bus, self.table, self.config
        bus.open()
        for axis in self.axes:
            ax = cfg.axis(axis)
            model = bus.ping(ax.id)
            if model != table.model_number:
                raise HardwareError(f"{axis} (ID {ax.id}): model number {model}, expected "
                                    f"{table.model_number} for an {table.name}; check bus.protocol "
                                    "and the IDs in the rig configuration")
        # from here on opening changes the servos' state (and they may still have torque on from an
        # earlier session): a failure ends vented with torque off, as a fault does
        try:
            angles = self._setup_devices()
        except BaseException:
            for failure in self._vent_and_torque_off():
                log.error("open failed; %s", failure)
            raise
        log.info("opened %s on %s: axes %s, pressure device %s", table.name, self.port,
                 dict(zip(self.axes, self.ids)), cfg.pressure.id if self.regulator else "none")
        return angles

    def _setup_devices(self) -> AxisAngles:
        """Modes, return delay, status level, speed; goals = present; torque on; pressure device."""
        bus, table, cfg = self.bus, self.table, self.config
        speed_reg = table[table.speed_register]
        rpm_per_rad_s = 60.0 / (2 * math.pi)
        for axis in self.axes:
            ax = cfg.axis(axis)
            if bus.read(ax.id, table["status_return_level"]) != 2:
                # below 2 a servo does not answer writes: set it without waiting, then verify
                bus.write_without_reply(ax.id, table["status_return_level"], 2)
                if bus.read(ax.id, table["status_return_level"]) != 2:
                    raise HardwareError(f"{axis} (ID {ax.id}): status return level stays below 2")
                log.info("%s (ID %d): status return level set to 2 (reply to every instruction)",
                         axis, ax.id)
            bus.write(ax.id, table["torque_enable"], 0)
            if table.protocol == 1.0:
                for name in ("cw_angle_limit", "ccw_angle_limit"):
                    if bus.read(ax.id, table[name]) != 4095:
                        bus.write(ax.id, table[name], 4095)     # both 4095: multi-turn
            elif bus.read(ax.id, table["operating_mode"]) != 4:
                bus.write(ax.id, table["operating_mode"], 4)    # extended position
            bus.write(ax.id, table["return_delay"], round(cfg.bus.return_delay / 2e-6))
            counts = round(ax.speed * rpm_per_rad_s / table.speed_rpm_per_count)
            bus.write(ax.id, speed_reg, max(counts, 1) if ax.speed > 0 else 0)
        present = self._read_servos()
        angles = present[0]
        self._write_goals(angles)
        for axis in self.axes:
            bus.write(cfg.axis(axis).id, table["torque_enable"], 1)
        if self.regulator is not None:
            self.regulator.setup(cfg.pressure.bridge_watchdog)
        return angles

    def _close_backend(self) -> None:
        self.bus.close()

    def _write_goals(self, goals: AxisAngles) -> None:
        ticks = {self.config.axis(a).id: self.config.axis(a).goal_ticks(getattr(goals, a))
                 for a in self.axes}
        self.bus.sync_write(self.table["goal_position"], ticks)
        self._goal_ticks = ticks
        self._goals_unconfirmed = True       # until a read-back shows them

    def _set_pressure(self, pressure_abs: float) -> None:
        if self.regulator is not None:
            self.regulator.set_pressure(pressure_abs)

    def _read_servos(self) -> tuple[AxisAngles, AxisAngles, bool, dict[int, dict]]:
        blocks = self.bus.read_block(self.ids, self.table, *self.table.state_block)
        angles, goals, moving = {}, {}, False
        for axis in self.axes:
            ax = self.config.axis(axis)
            angles[axis] = ax.from_ticks(blocks[ax.id]["present_position"])
            goals[axis] = ax.from_ticks(blocks[ax.id]["goal_position"])
            moving = moving or bool(blocks[ax.id]["moving"])
        return AxisAngles(**angles), AxisAngles(**goals), moving, blocks

    def _read_backend(self) -> Reading:
        angles, goals, moving, _ = self._read_servos()
        if self.regulator is not None:
            pressure, vented = self.regulator.read()
        else:
            pressure, vented = P_ATM_PA, True
        return Reading(angles, goals, pressure, vented, moving)

    def _lost_goals(self) -> list[int]:
        _, _, _, blocks = self._read_servos()
        lost = [i for i, t in self._goal_ticks.items() if blocks[i]["goal_position"] != t]
        self._goals_unconfirmed = bool(lost)
        return lost

    def _poll(self) -> None:
        lost = self._lost_goals()
        if lost:
            # SYNC_WRITE has no status packet: a packet lost on the wire shows up here
            log.warning("goal positions of IDs %s not received (sync write lost); re-sent", lost)
            self.bus.sync_write(self.table["goal_position"], self._goal_ticks)
        if self.regulator is not None:
            self.regulator.read()

    def _wait_phase(self, deadline: float) -> None:
        super()._wait_phase(deadline)
        # a phase whose goals never reached the servos (every re-send lost, or no poll in a
        # late phase) is a lost command: the next phase would move them by two phases' steps
        # at once, out of step with the pressure (found by the fault campaign)
        if getattr(self, "_goals_unconfirmed", False):
            lost = self._lost_goals()
            if lost:
                raise CommError(f"goal positions of IDs {lost} not received within the phase "
                                f"(the SYNC_WRITE and its re-sends were lost)")

    def _heartbeat(self) -> None:
        self._read_servos()               # also raises on an error bit (overload while idle)
        if self.regulator is not None:
            self.regulator.read()

    def _vent_and_torque_off(self) -> list[str]:
        failures = []
        if self.regulator is not None:
            try:
                self.regulator.vent()
            except HardwareError as exc:
                failures.append(f"could not vent: {exc}")
        for axis in self.axes:
            ax = self.config.axis(axis)
            try:
                self.bus.write(ax.id, self.table["torque_enable"], 0)
            except DeviceError:
                continue            # an error bit (overload) in the reply: the write arrived
            except HardwareError as exc:
                failures.append(f"could not turn torque off on {axis} (ID {ax.id}): {exc}")
        return failures


class RigCheck:
    """Result of :func:`check_rig`: one row per device."""

    def __init__(self, rows: list[dict], protocol: float, port: str):
        self.rows = rows
        self.protocol = protocol
        self.port = port

    @property
    def ok(self) -> bool:
        return all(row["ok"] for row in self.rows)

    def table(self) -> str:
        lines = [f"rig check on {self.port} (Dynamixel protocol {self.protocol:g})",
                 f"{'device':<9} {'ID':>3} {'model':>6} {'ok':>3}  reading"]
        for row in self.rows:
            lines.append(f"{row['device']:<9} {row['id']:>3} {row['model'] if row['model'] is not None else '-':>6} "
                         f"{'yes' if row['ok'] else 'NO':>3}  {row['reading']}")
        return "\n".join(lines)


def check_rig(config: RigConfig, *, port: str | None = None) -> RigCheck:
    """Ping every device and read positions and pressure, without torque or pressure changes."""
    table = servo_table(config.bus.protocol_version)
    port = port or config.bus.port
    bus = DynamixelBus(port, config.bus.baud, config.bus.protocol_version, retries=config.bus.retries)
    bus.open()
    rows = []
    try:
        for axis in config.enabled_axes():
            ax = config.axis(axis)
            row = {"device": axis, "id": ax.id, "model": None, "ok": False, "reading": ""}
            try:
                row["model"] = bus.ping(ax.id)
                ticks = bus.read(ax.id, table["present_position"])
                angle = ax.from_ticks(ticks)
                travel = config.axis_travel_per_rad(axis)
                # the raw angle is what zero_offset takes (the output angle also depends on direction)
                reading = (f"{math.degrees(angle):.2f} deg ({ticks} ticks, raw "
                           f"{math.degrees(ticks * RAD_PER_TICK):.2f} deg)")
                if travel is not None:
                    reading += f", {angle * travel * 1e3:.2f} mm"
                torque = bus.read(ax.id, table["torque_enable"])
                row["reading"] = reading + f", torque {'on' if torque else 'off'}"
                row["ok"] = row["model"] == table.model_number
                if not row["ok"]:
                    row["reading"] += f"; expected model {table.model_number}"
            except HardwareError as exc:
                row["reading"] = str(exc)
            rows.append(row)
        if config.pressure.enabled:
            ptable = pressure_table(config.bus.protocol_version)
            row = {"device": "pressure", "id": config.pressure.id, "model": None, "ok": False,
                   "reading": ""}
            try:
                row["model"] = bus.ping(config.pressure.id)
                p = bus.read(config.pressure.id, ptable["present_pressure"]) * PRESSURE_PA_PER_COUNT
                vent = bus.read(config.pressure.id, ptable["vent"])
                row["reading"] = f"{p / 1e3:.1f} kPa abs, valve {'vented' if vent else 'closed'}"
                row["ok"] = row["model"] == ptable.model_number
            except HardwareError as exc:
                row["reading"] = str(exc)
            rows.append(row)
    finally:
        bus.close()
    return RigCheck(rows, config.bus.protocol_version, port)
