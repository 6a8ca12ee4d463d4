"""The MPC's prediction model: one step is one duty cycle. All values in SI units (m, Pa, 1/m).

State ``x = (l, d, delta_s)``:

- ``l``: catheter (everted) length [m], as the executor estimates it (``catheter_length_m``);
- ``d``: tendon displacement at the drive [m] (``tendon_travel_m``), so the model's tendon length is
  ``l_t0 = l - d``;
- ``delta_s``: catheter lead over the sheath tip [m] (``Observation.catheter_lead_m``; > 0 when the
  catheter tip is ahead).

Input ``u = (du_l, du_d)``: the per-cycle insertion and tendon increments [m] (``Command.insert_m``,
``Command.tendon_m``). A commanded insertion grows the catheter by the fraction ``eta`` of it (the
growth efficiency: insertion drag, roller creep and sheath slip make the everted length lag the
servo travel; estimated on line by the controller, 1 by default). A grow cycle moves catheter and
sheath in tandem, so the lead changes only by the drift the duty cycle leaves per metre of
commanded insertion, ``rho`` (estimated on line, 0 by default)::

    l+ = l + eta du_l,   d+ = d + du_d,   delta_s+ = delta_s + rho du_l

The output is the tip ``(x, y)`` [m] of the CC arc of length ``l`` whose curvature an identified
mechanics (or kinematics) model predicts from ``(l, l_t0, P[, delta_s])`` at the gauge pressure ``P``
the observation is taken at. The model's free parameters enter as an input, so one built problem
serves every identification result of the same model.

Regularisation near the retracted start
---------------------------------------
The paper's models take the tendon as long as the everted catheter, ``K_t = E_t pi r_t^2 / l_t0``,
so at a fixed pull ``d`` the predicted curvature grows like ``d / (l - d)`` and goes to infinity as
the catheter retracts to ``l = d`` (negative, meaningless, below). Two physical facts bound it:

1. **Geometry caps the pull that bending can take up.** With the tendon at the lever ``r`` from the
   backbone, a CC arc shortens the tendon path by ``d = l r kappa / (1 + r kappa)`` (eq. (2)), so
   bending can absorb at most the fraction ``e_max = r kappa_max / (1 + r kappa_max)`` of the free
   length, with ``kappa_max = 1 / R_min`` and ``R_min = r_c``: a tube cannot bend to a radius below
   its own outer radius (its inner wall would fold). With ``r = r_c`` that is ``e_max = 1/2``. Drive
   travel beyond ``e_max l`` is taken by the part of the catheter held straight in the channel and
   by the tendon path behind it, not by the free length. The model therefore sees the *effective*
   displacement ``d_eff = d / (1 + (d / (e_max l))^n)^(1/n)``, a smooth saturation that equals
   ``d`` to 5e-4 relative up to ``d = e_max l / 2 = l / 4`` (``n = 8``; the shipped sweep's largest
   pull per length is 5 mm at 20 mm, where M2's curvature moves by 0.15 %), and tends to
   ``e_max l`` as ``l -> 0``. A tendon cannot push: a negative displacement is slack and bends
   nothing (``d_eff`` is taken of a smooth ``max(d, 0)`` of width 5 um).
2. **The free length cannot be shorter than the channel's exit.** The catheter's first
   ``l_floor`` (default 0.5 mm) sits in the exit of the active channel; the curvature is evaluated at
   ``l_m = (l + sqrt(l^2 + 4 l_floor^2)) / 2`` (a smooth max, ``l_m - l < l_floor^2 / l``: 12.5 um at
   20 mm), while the tip map uses ``max(l, 0)``. At ``l -> 0`` the tip goes to the base, as it must.

With both, ``kappa`` stays bounded by the model's value at ``d / l = e_max`` and the tip and its
derivatives are finite for every ``l >= 0`` (tests: derivatives against central differences at the
retracted start and across the domain).
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np

from ..models import Model, cc_tip
from ..params import ParamSet, param

__all__ = ["PredictionSettings", "PredictionModel", "NX", "NU", "STATE_NAMES", "INPUT_NAMES"]

#: Sizes and names of the state and input vectors.
NX, NU = 3, 2
STATE_NAMES = ("l", "d", "delta_s")
INPUT_NAMES = ("du_l", "du_d")


@dataclasses.dataclass(frozen=True)
class PredictionSettings(ParamSet):
    """Regularisation of the prediction model near the retracted start (see the module docstring)."""

    kind = "MPC prediction-model settings"

    min_bend_radius: float = param(
        0.6e-3, "m", "smallest bending radius of the catheter's centreline; sets the pull fraction "
        "e_max = r / (r + R_min) the free length can absorb", bounds=(0.0, 1.0), open_lower=True,
        source="geometry: a tube of outer radius r_c = 0.6 mm cannot bend to a radius below its "
        "own (its inner wall would fold); Fig. 5 reaches ~50 1/m", edge_unit="mm")
    length_floor: float = param(0.5e-3, "m", "free length of the channel's exit (smooth floor of l "
                                "in the curvature)", bounds=(0.0, 0.01), open_lower=True,
                                source="assumption", edge_unit="mm")
    saturation_order: int = param(8, "1", "order n of the smooth pull saturation", bounds=(2, 32))
    slack_width: float = param(5e-6, "m", "width of the smooth max(d, 0) (tendon slack)",
                               bounds=(0.0, 1e-3), open_lower=True, source="assumption",
                               edge_unit="mm")


def _smooth_pos(x, width):
    """A smooth ``max(x, 0)`` of the given width (``(x + sqrt(x^2 + w^2)) / 2``)."""
    return 0.5 * (x + ca.sqrt(x * x + width * width))


class PredictionModel:
    """One duty cycle of the robot as CasADi Functions, on a registered model (any of the six).

    Parameters
    ----------
    model
        A :class:`mammobot_oc.models.Model` (``get_model(name, params)``); its ``forward`` gives the
        curvature. Its free parameters are an input of every Function here (``params``), so the
        values of an identification result are passed at evaluation, not built in.
    settings
        Regularisation near the retracted start (:class:`PredictionSettings`).
    lever
        Tendon lever arm [m] for the pull fraction ``e_max`` (default the model's ``r_c``, as the
        paper's models use).

    Functions (all SI): ``step(x, u, rho, eta) -> x_next``; ``curvature(x, P, params) -> kappa``;
    ``tip(x, P, params) -> tip`` (2,) = (lateral x, insertion y); ``tip_disturbed(x, P, params,
    dkappa)``: the tip of the arc whose curvature is the model's plus ``dkappa`` (the controller's
    curvature-disturbance estimate); ``effective_pull(l, d) -> d_eff``.
    """

    def __init__(self, model: Model, settings: PredictionSettings | None = None, *,
                 lever: float | None = None, sym=ca.SX):
        self.model = model
        self.settings = PredictionSettings() if settings is None else settings
        self.lever = float(model.params.r_c if lever is None else lever)
        self.n_params = len(model.free)
        s = self.settings
        #: largest fraction of the free length the tendon pull can take up by bending
        self.pull_fraction_max = self.lever / (self.lever + s.min_bend_radius)

        x, u = sym.sym("x", NX), sym.sym("u", NU)
        rho, P = sym.sym("rho"), sym.sym("P")
        p = sym.sym("params", self.n_params)
        l, d, delta_s = x[0], x[1], x[2]

        l_m, d_eff = self._regularised(l, d)
        args = [l_m, l_m - d_eff, P] + ([delta_s] if model.has_delta_s else []) + [p]
        kappa = model.forward(*args)
        tip_x, tip_y, _ = cc_tip(ca.fmax(l, 0.0), kappa)

        eta, dk = sym.sym("eta"), sym.sym("dkappa")
        x_next = ca.vertcat(l + eta * u[0], d + u[1], delta_s + rho * u[0])
        self.step = ca.Function("mpc_step", [x, u, rho, eta], [x_next], ["x", "u", "rho", "eta"],
                                ["x_next"])
        self.curvature = ca.Function("mpc_curvature", [x, P, p], [kappa],
                                     ["x", "P", "params"], ["kappa"])
        self.tip = ca.Function("mpc_tip", [x, P, p], [ca.vertcat(tip_x, tip_y)],
                               ["x", "P", "params"], ["tip"])
        tip_dx, tip_dy, _ = cc_tip(ca.fmax(l, 0.0), kappa + dk)
        self.tip_disturbed = ca.Function("mpc_tip_disturbed", [x, P, p, dk],
                                         [ca.vertcat(tip_dx, tip_dy)],
                                         ["x", "P", "params", "dkappa"], ["tip"])
        ls, ds = sym.sym("l"), sym.sym("d")
        self.effective_pull = ca.Function("mpc_effective_pull", [ls, ds],
                                          [self._regularised(ls, ds)[1]], ["l", "d"], ["d_eff"])

    def _regularised(self, l, d):
        """The curvature's free length ``l_m`` and effective pull ``d_eff`` (module docstring)."""
        s = self.settings
        l_m = 0.5 * (l + ca.sqrt(l * l + 4.0 * s.length_floor ** 2))
        d_pos = _smooth_pos(d, s.slack_width)
        cap = self.pull_fraction_max * l_m
        n = float(s.saturation_order)
        return l_m, d_pos / (1.0 + (d_pos / cap) ** n) ** (1.0 / n)

    def __repr__(self):
        return (f"PredictionModel({self.model.name!r}, free={self.model.free}, "
                f"e_max={self.pull_fraction_max:.3g})")

    @property
    def name(self) -> str:
        return self.model.name

    def params_vector(self, values=None) -> np.ndarray:
        """The model's free parameters (SI): ``values`` if given, else the model's own."""
        p = self.model.params_vector() if values is None else np.asarray(values, float).ravel()
        if p.shape != (self.n_params,):
            raise ValueError(f"{self.model.name}: params must hold {self.n_params} values "
                             f"({', '.join(self.model.free) or 'none'}), got shape {p.shape}")
        return p

    def predict_tip(self, x, P: float, params=None) -> np.ndarray:
        """Tip (x, y) [m] at state ``x`` (numpy in, numpy out)."""
        return np.asarray(self.tip(np.asarray(x, float), float(P),
                                   self.params_vector(params))).ravel()

    def simulate(self, x0, inputs, rho: float = 0.0, eta: float = 1.0) -> np.ndarray:
        """States over a sequence of inputs ``(N, 2)``: an array ``(N + 1, 3)`` starting at ``x0``."""
        xs = [np.asarray(x0, float).ravel()]
        for u in np.atleast_2d(np.asarray(inputs, float)):
            xs.append(np.asarray(self.step(xs[-1], u, rho, eta)).ravel())
        return np.array(xs)
