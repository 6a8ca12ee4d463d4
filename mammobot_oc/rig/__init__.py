"""Rig layer: one assembly of executor, observer and clock from one YAML file.

::

    hardware/rigs/sim.yaml ──load_rig──► Rig ─┬─ executor: SimExecutor (twin) | DynamixelExecutor
                                              │            (emulator on a pty + twin, or the real bus)
                                              ├─ observer: TruthObserver (twin tips + seeded noise)
                                              │            | VisionObserver, optionally wrapped in
                                              │            PerturbedObserver (perturbations=)
                                              ├─ clock:    simulated (sim) | monotonic
                                              └─ truth():  GroundTruth (simulated rigs) | None

Example::

    from mammobot_oc.hardware import Command
    from mammobot_oc.rig import load_rig

    with load_rig("sim") as rig:
        report = rig.executor.apply(Command("grow", rig.limits.insert_per_cycle_m))
        print(report.catheter_length_m, rig.observer.observe().catheter_tip, rig.truth())

The controller and the runner see only the executor contract, the observer protocol and the
clock; which backend is underneath is the rig file's business.
"""

from .assembly import RIGS_FOLDER, Rig, load_rig, rig_names
from .clock import Clock, MonotonicClock, SimulatedClock
from .errors import RigError
from .observers import Observer, TruthNoise, TruthObserver
from .perturbations import (PERTURBATIONS_FILE, ObserverPerturbations, Perturbations,
                            PerturbedObserver, load_perturbations)
from .spec import ExecutorSpec, ObserverSpec, RigSpec, load_rig_spec
from .truth import GroundTruth, ground_truth_of

__all__ = ["Rig", "load_rig", "rig_names", "RIGS_FOLDER", "Clock", "MonotonicClock", "SimulatedClock",
           "RigError", "Observer", "TruthNoise", "TruthObserver", "ExecutorSpec", "ObserverSpec",
           "RigSpec", "load_rig_spec", "GroundTruth", "ground_truth_of", "SimExecutor",
           "Perturbations", "ObserverPerturbations", "PerturbedObserver", "load_perturbations",
           "PERTURBATIONS_FILE"]


def __getattr__(name):
    # SimExecutor pulls in the twin (CasADi); import it on first use
    if name == "SimExecutor":
        from .sim_executor import SimExecutor
        return SimExecutor
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
