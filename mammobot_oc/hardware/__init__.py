"""Hardware layer: the executor protocol, the Dynamixel rig and its bus emulator, the duty cycle.

::

    control ──Command(insert_m, tendon_m, roll_rad)──► Executor.apply ──► ActuatorReport
                                                         │ duty cycle (paper III-D), limits,
                                                         │ watchdog, safe stop (CycleExecutor)
                              ┌──────────────────────────┴───────────────────────┐
                        SimExecutor (twin)                       DynamixelExecutor
                                                     DynamixelBus (dynamixel-sdk) + PressureRegulator
                                                                │ pyserial
                                                OpenCM bridge (hardware/) ── or ── EmulatorProcess (pty)

Example against the emulator (no hardware)::

    from mammobot_oc.hardware import (Command, DynamixelExecutor, EmulatorProcess,
                                      emulator_config_for, load_rig_config)
    rig = load_rig_config("hardware/rig.yaml")
    with EmulatorProcess(emulator_config_for(rig)) as emu:
        with DynamixelExecutor(rig, port=emu.port) as ex:
            report = ex.apply(Command(insert_m=1e-3))      # one growth cycle (2 s)

Only :mod:`.dxl_bus` imports ``dynamixel_sdk``; register addresses live in :mod:`.control_table`.
"""

from .config import (AXES, DEFAULT_RIG_FILE, BusConfig, PressureConfig, RigConfig, SafetyConfig, ServoAxisConfig,
                     load_rig_config)
from .control_table import MX64_P1, MX64_P2, ControlTable, Register, decode_error
from .duty_cycle import CyclePlan, Phase, net_insert_per_cycle_m, plan_cycle
from .dynamixel_executor import DynamixelExecutor, RigCheck, check_rig
from .emulator import EmulatorConfig, EmulatorProcess, Fault, WriteEvent, emulator_config_for
from .errors import CommandRefused, CommError, DeviceError, ExecutorFaulted, HardwareError
from .executor import ActuatorReport, AxisAngles, Command, Executor, PhaseRecord

__all__ = ["AXES", "DEFAULT_RIG_FILE", "BusConfig", "PressureConfig", "RigConfig", "SafetyConfig", "ServoAxisConfig",
           "load_rig_config", "MX64_P1", "MX64_P2", "ControlTable", "Register", "decode_error",
           "CyclePlan", "Phase", "net_insert_per_cycle_m", "plan_cycle", "DynamixelExecutor",
           "RigCheck", "check_rig", "EmulatorConfig", "EmulatorProcess", "Fault", "WriteEvent",
           "emulator_config_for", "CommandRefused", "CommError", "DeviceError", "ExecutorFaulted",
           "HardwareError", "ActuatorReport", "AxisAngles", "Command", "Executor", "PhaseRecord",
           "SimExecutor"]


def __getattr__(name):
    # SimExecutor pulls in the twin (CasADi); import it on first use, so the emulator's process
    # and the Dynamixel path start fast
    if name == "SimExecutor":
        from .sim_executor import SimExecutor
        return SimExecutor
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
