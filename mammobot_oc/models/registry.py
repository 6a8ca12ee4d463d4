"""The model registry: models by name with their default free parameters.

>>> from mammobot_oc.models import get_model
>>> m2 = get_model("M2")               # Table I values, free parameters EI_c and E_t
>>> m2.free
('EI_c', 'E_t')
>>> round(float(m2.curvature(l=0.06, l_t0=0.058, P=20e3)), 3)  # doctest: +SKIP

Further models (for example the physically consistent energy model beyond the paper) register
themselves with :func:`register_model`.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import casadi as ca

from ..params import RobotParams, load_robot_params
from .paper import Model, build_k1, build_k2, build_m1, build_m2, build_m3

__all__ = ["ModelEntry", "register_model", "get_model", "model_names", "model_entries",
           "PAPER_MODELS"]


@dataclasses.dataclass(frozen=True)
class ModelEntry:
    """A registered model: its builder, default free parameters and optional extra free ones."""

    name: str
    builder: Callable[..., Model]
    free: tuple[str, ...]
    extra: tuple[str, ...] = ()
    from_paper: bool = True
    summary: str = ""


_REGISTRY: dict[str, ModelEntry] = {}

#: The paper's five models, in Table II's order.
PAPER_MODELS = ("K1", "K2", "M1", "M2", "M3")


def register_model(entry: ModelEntry, *, replace: bool = False) -> None:
    """Add a model to the registry (``replace=True`` to overwrite an existing name)."""
    if entry.name in _REGISTRY and not replace:
        raise ValueError(f"a model named {entry.name!r} is already registered")
    _REGISTRY[entry.name] = entry


def model_names() -> tuple[str, ...]:
    """Names of all registered models (the paper's five first)."""
    return tuple(_REGISTRY)


def model_entries() -> tuple[ModelEntry, ...]:
    return tuple(_REGISTRY.values())


def get_model(name: str, params: RobotParams | str | None = None, *, free=None,
              sym=ca.SX) -> Model:
    """Build model ``name`` on ``params`` (a :class:`RobotParams`, ``"paper"`` or a YAML path).

    ``free`` overrides the free parameters (names of :class:`RobotParams` fields), for example
    ``get_model("K2", free=("r_o",))`` to fit the tendon offset. ``sym`` is ``casadi.SX`` (default)
    or ``casadi.MX``.
    """
    if name not in _REGISTRY:
        raise KeyError(f"unknown model {name!r}; registered models: {', '.join(_REGISTRY)}")
    if params is None:
        params = load_robot_params("paper", warn=False)
    elif not isinstance(params, RobotParams):
        params = load_robot_params(params)
    if sym not in (ca.SX, ca.MX):
        raise TypeError(f"sym must be casadi.SX or casadi.MX, got {sym!r}")
    entry = _REGISTRY[name]
    return entry.builder(params, free=entry.free if free is None else tuple(free), sym=sym)


register_model(ModelEntry("K1", build_k1, (), summary="constant curvature, tendon at r_c"))
register_model(ModelEntry("K2", build_k2, (), extra=("r_o",),
                          summary="constant curvature, tendon offset r_o"))
register_model(ModelEntry("M1", build_m1, ("E_c", "E_t"), summary="virtual work, E_c"))
register_model(ModelEntry("M2", build_m2, ("EI_c", "E_t"), summary="virtual work, EI_c"))
register_model(ModelEntry("M3", build_m3, ("EI_c", "E_t"),
                          summary="virtual work, EI_c, misalignment delta_s"))
