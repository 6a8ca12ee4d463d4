"""Pure symbolic CasADi models, in SI units: CC geometry and the paper's five models.

A model is a set of named ``casadi.Function`` objects (see :mod:`mammobot_oc.models.paper`)::

    from mammobot_oc.models import get_model
    m = get_model("M2")                         # Table I values; free: EI_c, E_t
    m.forward                                   # (l, l_t0, P, params) -> kappa
    m.inverse                                   # (kappa, l, P, params) -> l_t0
    m.curvature(l=0.06, l_t0=0.0585, P=20e3)    # numpy in, numpy out
"""

from .geometry import (cc_inverse, cc_inverse_function, cc_tip, cc_tip_function, sinc, versinc)
from .paper import Model
from .registry import (PAPER_MODELS, ModelEntry, get_model, model_entries, model_names,
                       register_model)
from . import consistent  # registers the consistent energy model "MC" (beyond the paper)

__all__ = ["cc_inverse", "cc_inverse_function", "cc_tip", "cc_tip_function", "sinc", "versinc",
           "Model", "PAPER_MODELS", "ModelEntry", "get_model", "model_entries", "model_names",
           "register_model"]
