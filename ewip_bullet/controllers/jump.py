"""A model-based baseline for ``EWIP-Jump-v0``: the LQR for balance and tracking, plus a scripted jump.

Phases, by the wheel's position and speed (the controller knows the step, as the env's observation
tells a policy):

1. **approach**: the LQR tracks the reference;
2. **crouch**: within ``crouch_distance`` of the trigger point the link is pulled short
   (l → ``link_length_min``), so that the jump has the whole stroke;
3. **push**: once ``edge_x − x ≤ trigger_distance + trigger_lead · ẋ``, F_in = +F_max for ``push_time``:
   the bob is thrown up until it strikes the upper stop, which lifts the wheel;
4. **tuck**: F_in = −F_max for ``tuck_time``, pulling the airborne wheel up toward the bob;
5. **land**: the LQR again, to the end.

The torque is the LQR's in every phase, so the robot keeps balancing in the air.
:func:`ewip_bullet.evaluation.jump.tune_jump` grid-searches the timing.
"""

from __future__ import annotations

import numpy as np

from .. import schema
from ..robots.ewip.params import EWIPParams
from ..trajectory import PAPER_TRAJECTORY, Trajectory
from .base import Controller
from .lqr import LQRController

__all__ = ["JumpController"]


class JumpController(Controller):
    """LQR plus a jump timed by the distance to the step's edge and the speed (the module docstring).

    Args:
        edge_x: where the step is [m] (``StepTerrain.edge_x``).
        trigger_distance, trigger_lead: the push starts when ``edge_x − x ≤ trigger_distance +
            trigger_lead · ẋ`` [m, s].
        push_time, tuck_time: how long F_in is held at +F_max, then −F_max [s].
        crouch_distance: how far before the trigger point the link starts to shorten [m].
    """

    name = "lqr+jump"

    def __init__(self, trajectory: Trajectory = PAPER_TRAJECTORY, params: EWIPParams = EWIPParams(),
                 control_dt: float = 0.01, edge_x: float = 1.0, trigger_distance: float = 0.1,
                 trigger_lead: float = 0.15, push_time: float = 0.14, tuck_time: float = 0.12,
                 crouch_distance: float = 0.6) -> None:
        super().__init__(trajectory, params, control_dt)
        self.lqr = LQRController(trajectory, params, control_dt)
        self.edge_x = schema.number(edge_x, "edge_x")
        self.trigger_distance = schema.number(trigger_distance, "trigger_distance")
        self.trigger_lead = schema.number(trigger_lead, "trigger_lead", lo=0.0)
        self.push_time = schema.number(push_time, "push_time", lo=0.0, lo_open=True)
        self.tuck_time = schema.number(tuck_time, "tuck_time", lo=0.0)
        self.crouch_distance = schema.number(crouch_distance, "crouch_distance", lo=0.0)
        self.reset()

    def reset(self) -> None:
        self.lqr.reset()
        self.phase, self._t_phase = "approach", 0.0

    def _enter(self, phase: str, t: float) -> None:
        self.phase, self._t_phase = phase, t

    def act(self, state: np.ndarray, t: float) -> tuple[float, float]:
        tau, f_in = self.lqr.act(state, t)
        p = self.params
        x, x_dot, l, l_dot = float(state[0]), float(state[5]), float(state[4]), float(state[9])
        to_go = self.edge_x - x - (self.trigger_distance + self.trigger_lead * max(x_dot, 0.0))
        if self.phase in ("approach", "crouch"):
            if to_go <= 0.0:
                self._enter("push", t)
            elif to_go <= self.crouch_distance:
                self.phase = "crouch"
                # Hold the bob's weight and pull the link to its shortest, critically damped.
                hold = p.bob_mass * p.gravity * np.cos(float(state[2]))
                f_in = hold - 40.0 * (l - p.link_length_min) - 8.0 * l_dot
        if self.phase == "push":
            if t - self._t_phase < self.push_time - 1e-9:
                f_in = p.f_in_max
            else:
                self._enter("tuck", t)
        if self.phase == "tuck":
            if t - self._t_phase < self.tuck_time - 1e-9:
                f_in = -p.f_in_max
            else:
                self._enter("land", t)
        return float(tau), float(np.clip(f_in, -p.f_in_max, p.f_in_max))
