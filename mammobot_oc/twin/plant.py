"""The digital twin: a quasi-static MAMMOBOT plant stepped by actuator positions and pressure.

All values in SI units (rad, m, N, Pa, s), robot frame (origin at the base, ``y`` along insertion,
``x`` toward the tendon side, ``z = x cross y``). One step:

1. actuator angles to travel (``DriveParams``, m/rad), through the play (backlash) of each drive;
2. axial mechanics (:mod:`~mammobot_oc.twin.axial`): sheath growth above the threshold pressure,
   limited by the channel's feed; catheter insertion lagging through the tail's drag;
3. the planar rod (:mod:`~mammobot_oc.twin.rod`) in the bending plane, warm-started from the last
   step and with the tendon's tension profile kept between steps (friction memory);
4. out-of-plane droop under the out-of-plane part of the weight (linear beam, lever arms along the
   arc, torsion neglected: the droop is small), the sheath overhang
   (:mod:`~mammobot_oc.twin.sheath`), and the bending plane's roll and the base's tilt.

Deterministic: the only randomness is the optional step-to-step spread of the growth rate, drawn
from ``numpy.random.default_rng(seed)``, and the optional perturbation profiles
(:mod:`~mammobot_oc.twin.perturbations`: growth stalls, sheath set-back, parameter spread; all off
by default), each drawn from its own stream of the same seed.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..params import is_finite_real
from .axial import creep_travel, grow_sheath, insertion_drag, slip_insertion, tail_tension
from .ccfit import fit_cc_curvature
from .kinematics import base_rotation, play
from .params import TwinParams, load_twin_params
from .perturbations import TwinPerturbations, perturbation_rng, spread_params
from .rod import ROD_INPUTS, build_planar_rod
from .sheath import collapse_moment, overhang_shape
from .state import ActuatorPositions, TwinState

__all__ = ["Twin", "TwinSolverError", "MIN_ROD_LENGTH", "rod_functions", "RodSolution"]

#: Shortest rod solved (m): a retracted catheter is a 0.5 mm stub at the base, so the solver's grid
#: never collapses to zero length.
MIN_ROD_LENGTH = 0.5e-3

_ROD_CACHE: dict[int, dict] = {}


def rod_functions(n_steps: int) -> dict:
    """The rod's CasADi Functions for ``n_steps`` per segment, built once per process and cached."""
    if n_steps not in _ROD_CACHE:
        _ROD_CACHE[n_steps] = build_planar_rod(n_steps)
    return _ROD_CACHE[n_steps]




def _gauge_pressure(pressure, where: str) -> float:
    """``pressure`` as a float, checked: a finite gauge pressure in Pa, not below vacuum."""
    if not is_finite_real(pressure) or float(pressure) < -1e5:
        raise ValueError(f"{where}: pressure must be a finite gauge pressure in Pa (not below "
                         f"vacuum, -1e5 Pa), got {pressure!r}")
    return float(pressure)


class TwinSolverError(RuntimeError):
    """The rod's Newton solve did not converge; the message gives the configuration."""


@dataclasses.dataclass(frozen=True)
class RodSolution:
    """Planar solution at the nodes (bending-plane frame), SI."""

    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    u: np.ndarray
    T: np.ndarray
    base_moment: float
    tension: float
    rounds: int


class Twin:
    """Simulated MAMMOBOT: ``reset()`` then ``step(actuators, pressure, dt)``.

    Parameters
    ----------
    params : TwinParams, optional
        Defaults: :func:`load_twin_params` (the shipped YAML).
    seed : int
        Seed of the random effects (growth-rate spread, ``axial.growth_rate_cv``, and the
        perturbations).
    perturbations : TwinPerturbations, optional
        Growth stalls, sheath set-back and the per-run parameter spread (all off by default).
        The spread is drawn here, once: :attr:`params` holds the drawn set (:attr:`base_params`
        the set given). The stall and set-back events are drawn as the twin steps, from streams
        that go on across :meth:`reset` (a homed rig does not replay the same stalls).
    """

    def __init__(self, params: TwinParams | None = None, seed: int = 0, *,
                 perturbations: TwinPerturbations | None = None):
        if params is not None and not isinstance(params, TwinParams):
            raise TypeError(f"params must be TwinParams, got {type(params).__name__}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
            raise TypeError(f"seed must be an integer, got {seed!r}")
        if perturbations is not None and not isinstance(perturbations, TwinPerturbations):
            raise TypeError(f"perturbations must be TwinPerturbations, got "
                            f"{type(perturbations).__name__}")
        self.seed = int(seed)
        self.perturbations = perturbations if perturbations is not None else TwinPerturbations()
        #: the parameters given; :attr:`params` are these with the perturbations' spread drawn
        self.base_params = load_twin_params() if params is None else params
        self.params = spread_params(self.base_params, self.perturbations.spread, self.seed)
        self._stall_rng = perturbation_rng(self.seed, "stall")
        self._setback_rng = perturbation_rng(self.seed, "setback")
        self._state: TwinState | None = None

    # ------------------------------------------------------------------ public API
    @property
    def state(self) -> TwinState:
        """The last state (after :meth:`reset` or :meth:`step`)."""
        if self._state is None:
            raise RuntimeError("call reset() before reading the state")
        return self._state

    def reset(self) -> TwinState:
        """Retracted, unpulled, at rest; clears the friction and backlash memories."""
        self._rng = np.random.default_rng(self.seed)
        self._t = 0.0
        self._insert_out = 0.0           # drive outputs after backlash (m)
        self._insert_passed = 0.0        # insertion travel passed by the rollers (after creep)
        self._tip_angle = 0.0
        self._tendon_out = 0.0
        self._channel_out = 0.0
        self._catheter_length = 0.0
        self._sheath_length = 0.0
        self._z = np.zeros(2)            # [base moment, tendon tension]: warm start
        self._memory_dist = np.array([0.0])   # friction memory: distance from the tip (m) ...
        self._memory_T = np.array([0.0])      # ... and tension there (N)
        self._roll = 0.0
        self._last_pressure = 0.0        # gauge pressure of the last step (edges of the duty cycle)
        self._feed_lost = 0.0            # channel feed slipped during growth stalls (m)
        self._stall_until = -math.inf    # end of the present growth stall (twin time, s)
        self._setback_left = 0.0         # set-back still to come in this low phase (m)
        self._setback_rate = 0.0         # its speed (m/s)
        self._high_capacity = 0.0        # what the present / last growth phase could evert (m)
        self._state = self._assemble(pressure=0.0, stalled=False)
        return self._state

    def step(self, actuators: ActuatorPositions, pressure: float, dt: float) -> TwinState:
        """Hold ``actuators`` (rad) and the gauge ``pressure`` (Pa) for ``dt`` (s); return the state."""
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if not isinstance(actuators, ActuatorPositions):
            raise TypeError(f"actuators must be ActuatorPositions, got {type(actuators).__name__}")
        pressure, dt = _gauge_pressure(pressure, "step"), float(dt)
        if not math.isfinite(dt) or dt <= 0.0:
            raise ValueError(f"dt must be a positive duration in s, got {dt!r}")
        prm, drive = self.params, self.params.drive
        insert_before, channel_before = self._insert_out, self._channel_out
        self._insert_out = play(self._insert_out, actuators.insert * drive.insert_per_rad,
                                prm.axial.insert_backlash)
        self._tendon_out = play(self._tendon_out, actuators.tendon * drive.tendon_per_rad,
                                prm.tendon.backlash)
        self._channel_out = play(self._channel_out, actuators.channel * drive.channel_per_rad,
                                 prm.axial.channel_backlash)
        self._roll = actuators.roll
        ax = prm.axial
        factor = 1.0
        if ax.growth_rate_cv > 0.0:
            sigma = math.sqrt(math.log1p(ax.growth_rate_cv ** 2))
            factor = math.exp(self._rng.normal(0.0, sigma) - sigma ** 2 / 2.0)   # mean 1
        growth_stall = self._growth_stall(pressure, ax.p_threshold)
        if growth_stall:
            # the stalled tip does not evert, and the channel's rollers slip on the material
            residual = self.perturbations.stall.residual
            factor *= residual
            fed = self._channel_out - channel_before
            if fed > 0.0:
                self._feed_lost += (1.0 - residual) * fed
        self._sheath_length, stalled = grow_sheath(
            self._sheath_length, self._channel_out - self._feed_lost, pressure, dt,
            p_threshold=ax.p_threshold, growth_rate=ax.growth_rate, feed_ratio=ax.feed_ratio,
            rate_factor=factor)
        if self._feed_lost:
            # retracting the channel past the slipped material leaves nothing slipped
            self._feed_lost = min(self._feed_lost, max(self._channel_out, 0.0))
        self._sheath_setback(pressure, ax, dt)
        self._last_pressure = pressure
        contact = min(self._sheath_length, max(self._catheter_length, 0.0))
        drag = insertion_drag(pressure, contact, prm.catheter.r_c, ax.tail_mu, self._tip_angle)
        # the active channel stops the catheter at the base: retracting further only slips the
        # rollers on it, so neither the passed travel nor the length goes below zero
        self._insert_passed = max(
            self._insert_passed + creep_travel(self._insert_out - insert_before, drag, ax.roller_grip), 0.0)
        self._catheter_length = max(slip_insertion(self._catheter_length, self._insert_passed, drag,
                                                   ax.insertion_compliance), 0.0)
        self._t += dt
        self._state = self._assemble(pressure=pressure, stalled=stalled, growth_stall=growth_stall)
        return self._state

    def pose(self, length: float, tendon_displacement: float, pressure: float, *,
             sheath_length: float | None = None, roll: float = 0.0) -> TwinState:
        """Set the configuration directly (m, m, Pa): no drives, no growth; friction memory kept.

        For static studies (tests, figures): ``tendon_displacement`` is the travel at the drive
        after backlash, ``sheath_length`` defaults to ``length`` (aligned). The drive outputs are
        set to match (insertion = length, feed = sheath length / feed ratio), so :meth:`step` can
        continue from here.
        """
        for name, value in (("length", length), ("tendon_displacement", tendon_displacement),
                            ("sheath_length", 0.0 if sheath_length is None else sheath_length),
                            ("roll", roll)):
            if not is_finite_real(value):
                raise ValueError(f"pose: {name} must be a finite number, got {value!r}")
            if name in ("length", "sheath_length") and float(value) < 0.0:
                raise ValueError(f"pose: {name} must be 0 or more (m), got {value!r}")
        pressure = _gauge_pressure(pressure, "pose")
        if self._state is None:
            self.reset()
        self._catheter_length = float(length)
        self._sheath_length = float(length if sheath_length is None else sheath_length)
        # the drives are left where they would stand for this configuration, so that a step()
        # holding the matching angles changes nothing
        self._insert_out = self._insert_passed = float(length)
        self._channel_out = self._sheath_length / self.params.axial.feed_ratio
        self._tendon_out = float(tendon_displacement)
        self._roll = float(roll)
        self._feed_lost = self._setback_left = 0.0      # the posed sheath is all everted feed
        self._high_capacity = 0.0
        self._last_pressure = pressure
        self._state = self._assemble(pressure=pressure, stalled=False)
        return self._state

    # ------------------------------------------------------------------ internals
    def _growth_stall(self, pressure: float, p_threshold: float) -> bool:
        """Whether growth is stalled over this step (a perturbation; starts at a growth phase's onset).

        Every onset (the pressure rising above the threshold) draws the same two numbers whether
        a stall starts or not, so one seed gives one sequence of stalls.
        """
        stall = self.perturbations.stall
        if not stall.active:
            return False
        if pressure > p_threshold >= self._last_pressure:
            start, duration = self._stall_rng.random(), self._stall_rng.uniform(*stall.duration)
            if start < stall.probability and self._t >= self._stall_until:
                self._stall_until = self._t + duration
        return self._t < self._stall_until

    def _sheath_setback(self, pressure: float, ax, dt: float) -> None:
        """The tip inverting back after the pressure drops (a perturbation of the low phase).

        The draw is uniform in ``mean +- spread``, scaled down where the growth phase before the
        drop could not have re-everted the largest set-back: ``mean + spread`` is at most
        ``max_fraction`` of that phase's eversion capacity (growth speed x time above the
        threshold). The traced prototype re-everted its set-back every zig-zag; a twin drawn with
        a slower growth would otherwise lose more per low phase than it can regrow, and never grow.
        """
        setback = self.perturbations.setback
        if not setback.active:
            return
        if pressure > ax.p_threshold:
            if self._last_pressure <= ax.p_threshold:    # a growth phase starts
                self._high_capacity = 0.0
            self._high_capacity += ax.growth_rate * (pressure - ax.p_threshold) * dt
            self._setback_left = 0.0                     # growth pressure again: no more set-back
            return
        if self._last_pressure > ax.p_threshold:        # the drop of this zig-zag
            draw = setback.mean + setback.spread * self._setback_rng.uniform(-1.0, 1.0)
            largest = setback.mean + setback.spread
            scale = min(1.0, setback.max_fraction * self._high_capacity / largest)
            self._setback_left = draw * scale
            self._setback_rate = self._setback_left / setback.duration
        if self._setback_left > 0.0:
            step = min(self._setback_left, self._setback_rate * dt)
            self._setback_left -= step
            self._sheath_length = max(self._sheath_length - step, 0.0)

    def rod_vector(self, L, l_sheath, overhang, delta, pressure, g_local) -> np.ndarray:
        """The rod's input vector (ordered as ``ROD_INPUTS``) for a configuration (SI).

        ``L`` catheter length, ``l_sheath`` sheath-covered length, ``overhang`` sheath-only length
        beyond the tip, ``delta`` tendon travel at the drive, ``pressure`` gauge, ``g_local`` the
        gravity direction in the bending plane's frame.
        """
        c, t, s = self.params.catheter, self.params.tendon, self.params.sheath
        values = {
            "L": L, "l_sheath": l_sheath, "notch_length": c.notch_length,
            "EI_p": c.EI_proximal, "EI_n": c.EI_notched, "d_p": c.lever_proximal,
            "d_n": c.lever_notched, "EA": t.EA, "EA_pl": t.plateau_EA, "F_pl": t.plateau_force,
            "F_smooth": t.plateau_smoothing, "path": max(t.path_length, L),
            "c_drive": t.drive_compliance, "mu": t.mu,
            "M_c": collapse_moment(pressure, s.r_s, s.collapse_coefficient),
            "EI_m": s.EI_membrane, "w_c": c.weight_per_length, "w_s": s.weight_per_length,
            "g_x": g_local[0], "g_y": g_local[1], "h_over": overhang, "delta": delta,
            "K_ref": 1.0 / (t.path_length / t.EA + t.drive_compliance),
        }
        return np.array([values[name] for name in ROD_INPUTS], dtype=float)

    def solve_rod(self, p: np.ndarray, L: float) -> RodSolution:
        """Quasi-static planar solve for the input vector ``p``, warm-started from the last solve.

        Uses and updates nothing but the warm start read here; :meth:`step` and :meth:`pose` store
        the result (warm start and friction memory) afterwards.
        """
        num = self.params.numerics
        funcs = rod_functions(num.steps_per_segment)
        s_new = np.asarray(funcs["grid"](p)).ravel()
        dist_old = self._memory_dist[::-1]
        T_prev = np.interp(L - s_new, dist_old, self._memory_T[::-1])
        tol = np.array([num.newton_tol_moment, num.newton_tol_tension])
        for start in (self._z, np.zeros(2)):          # warm start first, then a cold start
            z = np.array(start, dtype=float)
            for rounds in range(1, num.max_rounds + 1):
                out = funcs["solve"](z, p, T_prev)
                z = np.asarray(out[0]).ravel()
                res = np.asarray(out[1]).ravel()
                if not np.all(np.isfinite(res)):
                    break
                # converged: tip moment balanced, and the tendon taut and compatible or slack
                tendon_ok = abs(res[1]) <= tol[1] or (z[1] == 0.0 and res[1] <= tol[1])
                if abs(res[0]) <= tol[0] and tendon_ok:
                    sol = [np.asarray(v).ravel() for v in out[2:]]
                    return RodSolution(*sol, base_moment=float(z[0]), tension=float(z[1]),
                                       rounds=rounds)
        names = dict(zip(ROD_INPUTS, p))
        raise TwinSolverError(f"rod solve did not converge (residual {res}) at L = {L * 1e3:.3f} mm, "
                              f"delta = {names['delta'] * 1e3:.4f} mm, M_c = {names['M_c']:.3g} N m")

    def _assemble(self, pressure: float, stalled: bool, growth_stall: bool = False) -> TwinState:
        prm = self.params
        cat, sh, mount = prm.catheter, prm.sheath, prm.mount
        L_c, l_s = self._catheter_length, self._sheath_length
        L = max(L_c, MIN_ROD_LENGTH)
        overhang = max(l_s - L, 0.0)
        R = base_rotation(mount.base_tilt, mount.base_tilt_azimuth, mount.base_roll + self._roll)
        g = mount.gravity
        g_local = R.T @ g
        p = self.rod_vector(L, min(max(l_s, 0.0), L), overhang, self._tendon_out, pressure, g_local)
        sol = self.solve_rod(p, L)
        self._z = np.array([sol.base_moment, sol.tension])
        self._tip_angle = float(sol.theta[-1])
        self._memory_dist, self._memory_T = L - sol.s, sol.T

        z_local, dz_tip = self._droop(sol, min(max(l_s, 0.0), L), overhang, g_local[2], pressure)
        local = np.column_stack([sol.x, sol.y, z_local])
        catheter = local @ R.T
        tangent = R @ np.array([math.sin(sol.theta[-1]), math.cos(sol.theta[-1]), dz_tip])
        tangent /= np.linalg.norm(tangent)
        M_c = collapse_moment(pressure, sh.r_s, sh.collapse_coefficient)
        collapsed = False
        if l_s > L:
            ov, collapsed = overhang_shape(catheter[-1], tangent, l_s - L, sh.weight_per_length,
                                           g, M_c, sh.EI_membrane)
            sheath = np.vstack([catheter, ov[1:]])
        else:
            sheath = self._truncate(catheter, sol.s, max(l_s, 0.0))
        if pressure <= 0.0 and l_s > 0.0:
            collapsed = True                             # a flaccid sheath cannot hold its shape
        kappa = fit_cc_curvature(sol.s, sol.x, sol.y)
        drive = prm.drive
        realised = ActuatorPositions(insert=self._insert_out / drive.insert_per_rad,
                                     tendon=self._tendon_out / drive.tendon_per_rad,
                                     channel=self._channel_out / drive.channel_per_rad,
                                     roll=self._roll)
        return TwinState(
            t=self._t, catheter_centreline=catheter, sheath_centreline=sheath,
            catheter_tip=catheter[-1].copy(), sheath_tip=sheath[-1].copy(),
            catheter_length=L_c, sheath_length=l_s, tendon_tension=sol.tension,
            tendon_tension_tip=float(sol.T[-1]), tendon_displacement=self._tendon_out,
            tip_angle=float(sol.theta[-1]), curvature_fit=float(kappa), pressure=pressure,
            tail_tension=tail_tension(pressure, sh.r_s), catheter_radius=cat.r_c,
            sheath_radius=sh.r_s, marker_length=cat.marker_length, stalled=bool(stalled),
            growth_stall=bool(growth_stall),
            slack=bool(sol.tension <= 0.0), collapsed=bool(collapsed), actuators=realised,
            solver_rounds=sol.rounds, catheter_arclength=sol.s.copy())

    def _droop(self, sol: RodSolution, l_sheath: float, overhang: float, g_z: float,
               pressure: float):
        """Out-of-plane deflection (m) at the nodes and its slope at the tip (linear beam).

        The out-of-plane part ``g_z`` of the weight bends the rod out of its plane. Small-deflection
        Euler-Bernoulli beam along the arc: ``z'' = M(s) / EI_tot(s)`` with ``M(s)`` the moment of
        the weight beyond ``s`` (lever arms along the arc) and ``EI_tot`` the catheter's stiffness
        plus the sheath's tangent stiffness at the in-plane curvature. Torsion is neglected.
        """
        c, sh = self.params.catheter, self.params.sheath
        s = sol.s
        ds = np.diff(s)
        mid = 0.5 * (s[1:] + s[:-1])
        sheathed = mid < l_sheath
        w = c.weight_per_length + sh.weight_per_length * sheathed
        F_tip = sh.weight_per_length * overhang
        shear = F_tip + np.concatenate([np.cumsum((w * ds)[::-1])[::-1], [0.0]])
        moment = F_tip * overhang / 2.0 + np.concatenate(
            [np.cumsum((0.5 * (shear[1:] + shear[:-1]) * ds)[::-1])[::-1], [0.0]])
        notched = mid > s[-1] - c.notch_length
        EI = np.where(notched, c.EI_notched, c.EI_proximal)
        M_c = max(collapse_moment(pressure, sh.r_s, sh.collapse_coefficient), 1e-15)
        u_mid = 0.5 * (sol.u[1:] + sol.u[:-1])
        EI_sheath = sh.EI_membrane / np.cosh(np.clip(sh.EI_membrane * u_mid / M_c, -300, 300)) ** 2
        curvature = g_z * 0.5 * (moment[1:] + moment[:-1]) / (EI + sheathed * EI_sheath)
        slope = np.concatenate([[0.0], np.cumsum(curvature * ds)])
        z = np.concatenate([[0.0], np.cumsum(0.5 * (slope[1:] + slope[:-1]) * ds)])
        return z, float(slope[-1])

    @staticmethod
    def _truncate(points: np.ndarray, s: np.ndarray, length: float) -> np.ndarray:
        """The polyline ``points`` (at arc lengths ``s``) cut at arc length ``length``."""
        if length <= 0.0:
            return points[:1].copy()
        keep = s < length
        end = np.array([np.interp(length, s, points[:, k]) for k in range(3)])
        return np.vstack([points[keep], end])
