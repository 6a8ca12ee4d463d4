"""Exceptions of the hardware layer: each says which device, which operation, and what happened."""

from __future__ import annotations

__all__ = ["HardwareError", "CommError", "DeviceError", "CommandRefused", "ExecutorFaulted"]


class HardwareError(RuntimeError):
    """Base class: the actuators could not do what was asked."""


class CommError(HardwareError):
    """No valid status packet after every attempt (timeout, corrupt reply, disconnected bus)."""

    def __init__(self, message: str, *, device_id: int | None = None, result: int | None = None):
        super().__init__(message)
        self.device_id = device_id
        self.result = result


class DeviceError(HardwareError):
    """A device answered with its error byte set (overload, range, ...), decoded in the message."""

    def __init__(self, message: str, *, device_id: int, error: int, meanings: list[str]):
        super().__init__(message)
        self.device_id = device_id
        self.error = error
        self.meanings = meanings


class CommandRefused(ValueError):
    """A command that the safety layer refuses (limits with ``limit_policy: refuse``, non-finite)."""


class ExecutorFaulted(HardwareError):
    """The executor stopped safely after a fault; ``close()`` and ``open()`` again to continue."""
