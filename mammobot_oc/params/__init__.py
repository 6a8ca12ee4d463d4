"""Physical parameters in SI units: Table I of the paper, the rig's drives and duty cycle, YAML I/O.

``load_robot_params("paper")`` gives Table I as printed (with warnings naming its inconsistencies);
``load_robot_params(path)`` a user's set. Every field carries its unit as metadata
(``RobotParams.unit_of("r_c") == "m"``).
"""

from .base import ParamError, ParamSet, ParamWarning, load_yaml_mapping, param
from .rig import DriveParams, DutyCycleParams
from .robot import PAPER_PARAMS_FILE, RobotParams, load_robot_params
from .units import P_ATM_PA, UnitError, kpa_abs_to_pa_gauge, pa_gauge_to_kpa_abs, parse_quantity, to_si

__all__ = ["ParamError", "ParamSet", "ParamWarning", "param", "load_yaml_mapping",
           "DriveParams", "DutyCycleParams", "RobotParams", "load_robot_params", "PAPER_PARAMS_FILE",
           "P_ATM_PA", "UnitError", "kpa_abs_to_pa_gauge", "pa_gauge_to_kpa_abs", "parse_quantity",
           "to_si"]
