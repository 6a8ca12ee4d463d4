"""The digital twin: a physics-based quasi-static MAMMOBOT plant (higher fidelity than every model).

All values in SI units, robot frame (origin at the base, ``y`` along insertion, ``x`` toward the
tendon side). The plant is a planar Kirchhoff rod of the notched catheter and its tendon inside the
pressurised sheath, with tendon compliance and plateau, capstan friction with memory, backlash,
pressure stiffening, the sheath overhang, weight, base misalignment, growth and insertion slip
(PHYSICS.md)::

    from mammobot_oc.twin import Twin, ActuatorPositions, load_twin_params

    twin = Twin(load_twin_params(), seed=0)
    state = twin.reset()
    state = twin.step(ActuatorPositions(insert=0.2, tendon=0.1, channel=0.1), pressure=30e3, dt=0.05)
    state.catheter_tip, state.sheath_tip, state.tendon_tension, state.slack

Layers: ``params`` (TwinParams, YAML, sampler) -> ``rod`` (CasADi planar statics; cross-checked by
``reference`` (scipy solve_ivp + root) and ``energy`` (minimum potential energy)) -> ``sheath``,
``axial``, ``kinematics`` -> ``plant`` (the stepping API, :class:`Twin`); ``perturbations`` (growth
stalls, sheath set-back, parameter spread, all off by default) act inside :meth:`Twin.step`.
"""

from .params import (PARAM_RANGES, TWIN_PARAMS_FILE, AxialParams, CatheterParams, MountParams,
                     NumericsParams, SheathParams, TendonParams, TwinParams, load_twin_params,
                     sample_twin_params)
from .perturbations import (GrowthStall, ParameterSpread, SheathSetback, TwinPerturbations,
                            spread_params)
from .plant import MIN_ROD_LENGTH, RodSolution, Twin, TwinSolverError, rod_functions
from .state import ActuatorPositions, TwinState

#: Version of the twin's physics, written into generated datasets.
TWIN_VERSION = "1.1"

__all__ = ["Twin", "TwinState", "ActuatorPositions", "TwinParams", "CatheterParams",
           "TendonParams", "SheathParams", "AxialParams", "MountParams", "NumericsParams",
           "load_twin_params", "sample_twin_params", "PARAM_RANGES", "TWIN_PARAMS_FILE",
           "TwinSolverError", "RodSolution", "rod_functions", "MIN_ROD_LENGTH", "TWIN_VERSION",
           "TwinPerturbations", "GrowthStall", "SheathSetback", "ParameterSpread", "spread_params"]
