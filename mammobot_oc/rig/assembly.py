"""Assemble a rig from one YAML file: executor, observer and clock, with the twin's truth when simulated.

::

    from mammobot_oc.rig import load_rig
    from mammobot_oc.hardware import Command

    with load_rig("sim", seed=3) as rig:              # hardware/rigs/sim.yaml
        report = rig.executor.apply(Command("grow", rig.limits.insert_per_cycle_m))
        observation = rig.observer.observe()          # stamped on rig.clock
        truth = rig.truth()                           # GroundTruth on a simulated rig, None on the real one

Backends: ``sim`` (:class:`~.sim_executor.SimExecutor` on the twin, simulated time), ``emulator``
(the real :class:`~mammobot_oc.hardware.DynamixelExecutor` and ``dynamixel-sdk`` over the pty bus
emulator, whose process steps the twin from the emulated servos; monotonic time) and ``dynamixel``
(the real rig). Closing the rig closes the executor first (vent, torque off), then the observer,
then the emulator's process.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from .. import resources
from ..hardware.config import RigConfig, load_rig_config
from ..hardware.duty_cycle import actuator_limits
from ..hardware.executor import ActuatorLimits
from ..params import ParamError
from .clock import Clock, MonotonicClock, SimulatedClock
from .errors import RigError
from .observers import Observer, TruthNoise, TruthObserver
from .perturbations import Perturbations, PerturbedObserver, load_perturbations
from .spec import RigSpec, load_rig_spec
from .truth import GroundTruth, ground_truth_of

__all__ = ["Rig", "load_rig", "rig_names", "RIGS_FOLDER"]

#: Where the shipped rigs live (a package resource: ``load_rig("sim")`` is ``hardware/rigs/sim.yaml``,
#: in a checkout or an installed wheel alike).
RIGS_FOLDER = "hardware/rigs"


def rig_names() -> list[str]:
    """Names of the shipped rigs (the YAML files of :data:`RIGS_FOLDER`)."""
    prefix = RIGS_FOLDER + "/"
    return sorted(Path(n).stem for n in resources.names("hardware")
                  if n.startswith(prefix) and n.endswith(".yaml") and "/" not in n[len(prefix):])


def _rig_file(path_or_name: str | Path) -> Path:
    text = str(path_or_name)
    if isinstance(path_or_name, Path) or "/" in text or text.endswith((".yaml", ".yml")):
        return Path(path_or_name)
    try:
        return resources.path(f"{RIGS_FOLDER}/{text}.yaml")
    except resources.ResourceError:
        raise RigError(f"no shipped rig named {text!r} ({RIGS_FOLDER}: {', '.join(rig_names()) or 'none'}); "
                       "give a rig name or the path of a rig YAML file") from None


class Rig:
    """An executor, an observer and a clock that belong together; a context manager.

    Attributes
    ----------
    executor : Executor
        The backend that runs commands (available once the rig is open on the emulator rig,
        whose executor needs the emulator's port).
    observer : Observer
    clock : Clock
        ``now()`` in s: simulated time on the ``sim`` rig, monotonic time otherwise.
    spec : RigSpec
        The loaded rig specification.
    limits : ActuatorLimits
        The executor's envelope (known before opening).
    perturbations : Perturbations
        The perturbation profiles the rig runs with (all off by default).
    """

    def __init__(self, spec: RigSpec, hardware: RigConfig, *, executor=None, executor_factory=None,
                 observer_factory, clock: Clock, twin_state=None, resources=(),
                 perturbations: Perturbations | None = None):
        self.spec = spec
        self.perturbations = perturbations if perturbations is not None else Perturbations()
        self.hardware = hardware
        self.clock = clock
        self._executor = executor
        self._executor_factory = executor_factory
        self._twin_state = twin_state
        self._resources = list(resources)
        self._started: list = []
        self.observer: Observer = observer_factory(self)
        self._limits = actuator_limits(hardware)
        self.is_open = False

    # ------------------------------------------------------------------ parts
    @property
    def executor(self):
        if self._executor is None:
            raise RigError(f"the {self.spec.executor.backend} rig's executor exists once the rig is open "
                           "(use `with load_rig(...) as rig:`)")
        return self._executor

    @property
    def limits(self) -> ActuatorLimits:
        return self._executor.limits if self._executor is not None else self._limits

    @property
    def emulator(self):
        """The bus emulator's :class:`~mammobot_oc.hardware.emulator.EmulatorProcess` of the
        emulator rig (its fault injection, register history and state), else ``None``."""
        for resource in self._resources:
            if isinstance(resource, _TwinEmulator):
                return resource.process
        return None

    def twin_state(self):
        """The twin's present :class:`~mammobot_oc.twin.TwinState` (simulated rigs), else ``None``.

        The one way to the simulated plant's state (what a synthetic camera renders)."""
        if self._twin_state is None:
            return None
        return self._twin_state()

    def truth(self) -> GroundTruth | None:
        """Ground truth on the rig clock (simulated rigs); ``None`` on the real rig."""
        state = self.twin_state()
        return None if state is None else ground_truth_of(state, self.clock.now())

    # ------------------------------------------------------------------ life cycle
    def open(self) -> "Rig":
        if self.is_open:
            raise RigError("the rig is already open")
        try:
            for resource in self._resources:
                resource.start()
                self._started.append(resource)
            if self._executor is None:
                self._executor = self._executor_factory()
            self._executor.open()
            self.observer.open()
        except BaseException:
            self._close_all()
            raise
        self.is_open = True
        return self

    def close(self) -> None:
        """Executor first (vent, torque off), then the observer, then the emulator (idempotent)."""
        self._close_all()
        self.is_open = False

    def _close_all(self) -> None:
        try:
            if self._executor is not None:
                self._executor.close()
        finally:
            try:
                self.observer.close()
            finally:
                while self._started:
                    self._started.pop().stop()

    def __enter__(self) -> "Rig":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return (f"Rig(executor={self.spec.executor.backend!r}, observer={self.spec.observer.backend!r}, "
                f"file={str(self.spec.path)!r})")


#: How long the emulator's process may take to build the twin (import CasADi, build the rod's
#: Functions) before its bus answers; only a guard against a hang, generous for a loaded machine.
EMULATOR_TWIN_READY_S = 300.0


class _TwinEmulator:
    """The emulator process of the emulator rig, started once its twin is built.

    The process announces its port before it builds the twin (seconds: CasADi), and serves the
    bus only afterwards; the first twin-state answer marks the bus ready, so the executor's
    first ping does not time out.
    """

    def __init__(self, config):
        from ..hardware.emulator import EmulatorProcess
        self.process = EmulatorProcess(config)

    @property
    def port(self):
        return self.process.port

    @property
    def alive(self) -> bool:
        return self.process.alive

    def twin_state(self):
        return self.process.plant_state()

    def start(self) -> None:
        import time
        self.process.start()
        deadline = time.monotonic() + EMULATOR_TWIN_READY_S
        while True:
            try:
                self.process.plant_state()
                return
            except RuntimeError:
                if not self.process.alive or time.monotonic() > deadline:
                    self.process.stop()
                    raise RigError(f"the emulator's process did not build its twin within "
                                   f"{EMULATOR_TWIN_READY_S:g} s") from None

    def stop(self) -> None:
        self.process.stop()


def _truth_observer(spec: RigSpec):
    noise = TruthNoise(noise_m=spec.observer.noise, dropout=spec.observer.dropout)

    def make(rig: Rig):
        return TruthObserver(rig.truth, noise, seed=spec.seed)
    return make


def _perturbed_observer(make, perturbations: Perturbations, seed: int):
    """``make`` (an observer factory) wrapped in the observer-side perturbations."""
    def make_perturbed(rig: Rig):
        def tangent():
            truth = rig.truth()
            return None if truth is None else truth.catheter_tangent
        return PerturbedObserver(make(rig), perturbations.observer, seed=seed, tangent=tangent)
    return make_perturbed


def load_rig(path_or_name: str | Path = "sim", *, seed: int | None = None, twin_params=None,
             hardware: RigConfig | None = None, perturbations: Perturbations | None = None) -> Rig:
    """The rig of a rig file or of a shipped rig's name (``"sim"``, ``"emulator"``, ...).

    Parameters
    ----------
    path_or_name : str or Path
        A rig YAML file, or the name of one in ``hardware/rigs/``.
    seed : int, optional
        Overrides the file's seed (twin and observer noise).
    twin_params : TwinParams, optional
        Overrides the file's twin parameter file (simulated rigs).
    hardware : RigConfig, optional
        Overrides the file's hardware configuration (limits, duty cycle, speeds).
    perturbations : Perturbations, optional
        Perturbation profiles (:mod:`~.perturbations`; a YAML file or a mapping is read with
        :func:`~.perturbations.load_perturbations`): the twin-side ones act in the simulated
        rigs' twin, the observer-side ones wrap the observer. ``None``: none (the default).
        Drawn from the rig's seed. A real rig refuses twin-side profiles (it has no twin).

    Nothing is opened: ``with load_rig(...) as rig`` opens it (and starts the emulator).
    """
    spec = load_rig_spec(_rig_file(path_or_name))
    if seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise RigError(f"load_rig: seed must be a non-negative integer, got {seed!r}")
        spec = dataclasses.replace(spec, seed=seed)
    if hardware is None:
        try:
            hardware = load_rig_config(spec.hardware_file)
        except ParamError as exc:
            raise RigError(f"{spec.path}: executor.hardware: {exc}") from None
    backend = spec.executor.backend
    perturbations = load_perturbations(perturbations)
    if backend == "dynamixel" and perturbations.twin.active:
        raise RigError(f"{spec.path}: a real rig (executor backend dynamixel) has no twin to perturb; "
                       f"only the observer perturbations apply ({perturbations.summary()})")
    if twin_params is None and spec.twin_file is not None and backend != "dynamixel":
        from ..twin import load_twin_params
        try:
            twin_params = load_twin_params(spec.twin_file)
        except ParamError as exc:
            raise RigError(f"{spec.path}: twin: {exc}") from None
    if spec.observer.backend == "truth":
        observer_factory = _truth_observer(spec)
    else:
        from .vision import build_vision_observer

        def observer_factory(rig):
            return build_vision_observer(spec, rig)
    if perturbations.observer.active:
        observer_factory = _perturbed_observer(observer_factory, perturbations, spec.seed)

    if backend == "sim":
        from .sim_executor import SimExecutor
        executor = SimExecutor(hardware, twin_params=twin_params, seed=spec.seed, step=spec.executor.step,
                               perturbations=perturbations.twin)
        return Rig(spec, hardware, executor=executor, observer_factory=observer_factory,
                   clock=SimulatedClock(executor.clock), twin_state=lambda: executor.twin_state,
                   perturbations=perturbations)
    if backend == "emulator":
        from ..hardware.dynamixel_executor import DynamixelExecutor
        from ..hardware.emulator import emulator_config_for
        from .twin_coupling import twin_plant
        emulator = _TwinEmulator(emulator_config_for(
            hardware, plant=twin_plant(hardware, seed=spec.seed, params=twin_params,
                                       perturbations=perturbations.twin)))
        clock = MonotonicClock()

        def state():
            return emulator.twin_state() if emulator.alive else None
        return Rig(spec, hardware, executor_factory=lambda: DynamixelExecutor(
                       hardware, port=emulator.port, clock=clock.now),
                   observer_factory=observer_factory, clock=clock, twin_state=state,
                   resources=[emulator], perturbations=perturbations)
    from ..hardware.dynamixel_executor import DynamixelExecutor
    clock = MonotonicClock()
    return Rig(spec, hardware, executor=DynamixelExecutor(hardware, clock=clock.now),
               observer_factory=observer_factory, clock=clock, perturbations=perturbations)
