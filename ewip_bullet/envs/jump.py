"""``EWIP-Jump-v0``: the paper's hold–move–hold to x = 2 m, with a step up across the path.

The analytic no-slip model cannot leave the ground; PyBullet can, and the extendable link can throw
the wheel up: full extension from l = 0.25 m at F_in = 5 N lifts it ~6.7 cm, while a 4 cm edge cannot
be rolled up slowly (that needs ~5.6 N at the axle, against τ_max / R_w = 5 N). So this env is
PyBullet-only.

## The terrain

The lower level is the sim's ground plane (z = 0); the upper level is a static box from
``terrain.edge_x`` on, its top at z = ``terrain.height``; both take the terrain's friction and
restitution. The robot and its URDF are those of ``EWIP-v0``.

## Observation

The observation of :class:`~ewip_bullet.envs.ewip_env.EWIPEnv` (with the same options), then three
entries a robot could sense:

=====  ==========================================================================
index  meaning
=====  ==========================================================================
-3     ``edge_x − x``: the distance from the wheel's centre to the step's edge [m]
-2     the step's height ``h`` [m]
-1     the wheel's clearance: ``z − R_w − ground(x)``, the height of its lowest
       point above the ground under its centre [m]
=====  ==========================================================================

## Episode end

- a fall (|θ| > π/4), as in ``EWIP-v0``;
- the wheel striking the step's face and stalling there: in contact with the face (a contact normal
  within 45° of horizontal) at |ẋ| < ``stall_speed`` for ``stall_time`` seconds (``info["stalled"]``);
- the end of the trajectory (truncation).

A start with the wheel inside the step (its edge behind or under the start) is refused by ``reset``
(``ValueError``), not resolved by the contact solver, which would throw the robot up.

``info["is_success"]`` (Gymnasium's and SB3's key) is given at the episode's end: true when the robot
did not fall, stands on the upper level and ends within :data:`ewip_bullet.task.SUCCESS_TOLERANCE`
of the goal. ``info["on_upper_level"]`` and ``info["clearance"]`` are given every step.

## Arguments

Those of :class:`~ewip_bullet.envs.ewip_env.EWIPEnv` (``backend="analytic"`` is refused), and:

=================  ====================  ==================================================
argument           default               meaning
=================  ====================  ==================================================
``terrain``        ``StepTerrain()``     the step (height, edge, friction, restitution), or
                                         a mapping of its fields
``stall_time``     0.5                   [s] at the face before a stall ends the episode
``stall_speed``    0.05                  [m/s] below which the wheel counts as stalled
=================  ====================  ==================================================

Randomizing the step (``h`` within 2–5 cm, the edge ±0.2 m) is the ``step_randomization`` wrapper
(:class:`~ewip_bullet.envs.wrappers.StepRandomization`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pybullet
from gymnasium import spaces

from .. import schema
from ..robots.ewip.sim import EWIPSim
from ..task import SUCCESS_TOLERANCE, final_x_error
from .ewip_env import EWIPEnv
from .spec import JUMP_ENV_KWARGS

__all__ = ["StepTerrain", "EWIPJumpEnv", "JUMP_EXTRA_OBS", "add_step", "step_observation"]

#: Entries appended to the observation (see the module docstring).
JUMP_EXTRA_OBS = ("distance_to_edge", "step_height", "wheel_clearance")

_HALF_WIDTH = 4.0   # [m] the box's half extent across the plane (y): the camera looks down on its top
_LENGTH = 50.0      # [m] the upper level's length along x
#: The upper level's colour (RGBA, 0–1): a slate blue, apart from the checkered lower level.
STEP_RGBA = (0.45, 0.52, 0.66, 1.0)


@dataclass(frozen=True)
class StepTerrain:
    """A step up of ``height`` at ``edge_x``. ``friction`` of both levels (``None``: the robot's
    ``EWIPParams.ground_friction``) and their ``restitution``."""

    height: float = dataclasses.field(default=0.04, metadata={"lo": 0.0, "hi": 0.2})
    edge_x: float = 1.0
    friction: float | None = dataclasses.field(default=None, metadata={"lo": 0.0})
    restitution: float = dataclasses.field(default=0.0, metadata={"lo": 0.0, "hi": 1.0})

    def __post_init__(self) -> None:
        schema.number(self.height, "StepTerrain.height", lo=0.0, hi=0.2)
        schema.number(self.edge_x, "StepTerrain.edge_x")
        if self.friction is not None:
            schema.number(self.friction, "StepTerrain.friction", lo=0.0)
        schema.number(self.restitution, "StepTerrain.restitution", lo=0.0, hi=1.0)

    def ground(self, x: float) -> float:
        """The ground's height under ``x`` [m]."""
        return self.height if x >= self.edge_x else 0.0

    @classmethod
    def of(cls, spec: "StepTerrain | dict[str, Any] | None") -> "StepTerrain":
        if spec is None:
            return cls()
        if isinstance(spec, cls):
            return spec
        return schema.parse_dataclass(cls, spec, "terrain")


def step_observation(state, terrain: StepTerrain, wheel_radius: float) -> np.ndarray:
    """The three entries :data:`JUMP_EXTRA_OBS` of a 10-state: the env's and a loaded policy's, once."""
    x, z = float(state[0]), float(state[1])
    return np.array([terrain.edge_x - x, terrain.height, z - wheel_radius - terrain.ground(x)])


def add_step(sim: EWIPSim, terrain: StepTerrain) -> int:
    """Put the upper level of ``terrain`` into ``sim`` (replacing an earlier one): a static box from the
    edge on, its top at the step's height; the sim's ground plane is the lower level. Returns its body id
    (also ``sim.step_id``). The renderer uses it too, so that videos show the step the robot met."""
    c, t = sim.client_id, terrain
    if getattr(sim, "step_id", None) is not None:   # the box of an earlier terrain
        pybullet.removeBody(sim.step_id, physicsClientId=c)
    friction = sim.params.ground_friction if t.friction is None else t.friction
    pybullet.changeDynamics(sim.ground_id, -1, lateralFriction=friction, restitution=t.restitution,
                            physicsClientId=c)
    half = [_LENGTH / 2, _HALF_WIDTH, t.height / 2]
    shape = pybullet.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half, physicsClientId=c)
    visual = pybullet.createVisualShape(pybullet.GEOM_BOX, halfExtents=half, rgbaColor=list(STEP_RGBA),
                                        physicsClientId=c)
    sim.step_id = pybullet.createMultiBody(0, shape, visual, [t.edge_x + _LENGTH / 2, 0.0, t.height / 2],
                                           physicsClientId=c)
    pybullet.changeDynamics(sim.step_id, -1, lateralFriction=friction, restitution=t.restitution,
                            rollingFriction=0.0, spinningFriction=0.0, physicsClientId=c)
    return sim.step_id


class EWIPJumpEnv(EWIPEnv):
    """The paper's tracking task with a step up across the path (see the module docstring)."""

    def __init__(self, terrain: StepTerrain | dict[str, Any] | None = None, stall_time: float = 0.5,
                 stall_speed: float = 0.05, **kwargs: Any) -> None:
        if kwargs.get("backend", "pybullet") != "pybullet":
            raise ValueError("EWIP-Jump-v0 runs in PyBullet only: the analytic model assumes the wheel rolls on "
                             "flat ground without slipping, so it can neither jump nor meet a step")
        self.terrain = StepTerrain.of(terrain)
        self.stall_time = schema.number(stall_time, "stall_time", lo=0.0, lo_open=True)
        self.stall_speed = schema.number(stall_speed, "stall_speed", lo=0.0)
        self._terrain_dirty = False
        super().__init__(**{**JUMP_ENV_KWARGS, **kwargs})   # EWIPJumpEnv() is gymnasium.make("EWIP-Jump-v0")
        base = self.obs_dim
        self.obs_dim = base + len(JUMP_EXTRA_OBS)
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.obs_dim,), np.float32)
        self._stalled_for = 0.0

    # ----------------------------------------------------------------- terrain
    def _make_sim(self) -> EWIPSim:
        sim = super()._make_sim()
        self._build_terrain(sim)
        return sim

    def _build_terrain(self, sim: EWIPSim) -> None:
        add_step(sim, self.terrain)

    def set_terrain(self, terrain: StepTerrain | dict[str, Any]) -> None:
        """Use ``terrain`` from the next :meth:`reset` on (the step randomization wrapper uses this)."""
        terrain = StepTerrain.of(terrain)
        if terrain != self.terrain:
            self.terrain = terrain
            self._terrain_dirty = True

    # ----------------------------------------------------------------- episode
    def _validate_state(self, state) -> np.ndarray:
        s = super()._validate_state(state)
        floor = self.params.wheel_radius + self.terrain.ground(float(s[0]))
        if s[1] < floor - 1e-3:
            raise ValueError(f"EWIPJumpEnv.reset: z={s[1]:.4g} puts the wheel inside the step (its centre must be "
                             f"at least {floor:.4g} m high at x={s[0]:.4g})")
        return s

    def _refuse_a_start_inside_the_step(self, state: np.ndarray) -> None:
        """A wheel that starts overlapping the step (its edge behind or under the start) would be thrown out
        of it by the contact solver (to z = 0.4 m): refuse the episode instead."""
        t, radius = self.terrain, self.params.wheel_radius
        x, z = float(state[0]), float(state[1])
        nearest_x, nearest_z = max(x, t.edge_x), min(max(z, 0.0), t.height)   # the step's nearest point
        if t.height > 0 and math.hypot(x - nearest_x, z - nearest_z) < radius - 1e-3:
            raise ValueError(f"EWIPJumpEnv.reset: the wheel starts inside the step (x={x:.4g} m, z={z:.4g} m; the "
                             f"step rises {t.height:g} m at edge_x={t.edge_x:g} m): put the edge ahead of the start "
                             f"(edge_x > x + wheel_radius = {x + radius:.4g} m) or start on top of the step")

    def _extras(self, state: np.ndarray) -> np.ndarray:
        return step_observation(state, self.terrain, self.params.wheel_radius)

    def _on_upper_level(self, state: np.ndarray) -> bool:
        t = self.terrain
        return bool(state[0] > t.edge_x and state[1] > self.params.wheel_radius + t.height - 0.01)

    def _at_the_face(self) -> bool:
        """Whether the wheel touches the step's face (a contact normal within 45° of horizontal)."""
        sim = self.sim
        contacts = pybullet.getContactPoints(sim.robot_id, sim.step_id, sim.link_ids["wheel"], -1,
                                             physicsClientId=sim.client_id)
        return any(abs(c[7][0]) > np.sqrt(0.5) for c in contacts)

    def reset(self, *, seed=None, options=None):
        if self._terrain_dirty:
            self._build_terrain(self.sim)
            self._terrain_dirty = False
        obs, info = super().reset(seed=seed, options=options)
        self._refuse_a_start_inside_the_step(info["state"])
        self._stalled_for = 0.0
        extras = self._extras(info["state"])
        info.update(on_upper_level=self._on_upper_level(info["state"]), clearance=float(extras[2]))
        return np.concatenate([obs, extras.astype(np.float32)]), info

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        state = info["state"]
        extras = self._extras(state)
        stalled = False
        if not terminated and self._at_the_face() and abs(state[5]) < self.stall_speed:
            self._stalled_for += self.control_dt
            stalled = self._stalled_for >= self.stall_time - 1e-9
        else:
            self._stalled_for = 0.0
        if stalled:
            terminated, truncated = True, False
            reward = float(reward) - self.reward_fn.fall_penalty   # a stall ends the episode as a fall does
            info["reward_penalty"] = info.get("reward_penalty", 0.0) - self.reward_fn.fall_penalty
        upper = self._on_upper_level(state)
        info.update(stalled=stalled, on_upper_level=upper, clearance=float(extras[2]))
        if terminated or truncated:
            fell = bool(terminated)
            error = final_x_error(state[0], self.trajectory)
            info["is_success"] = (not fell) and upper and error <= SUCCESS_TOLERANCE
        return np.concatenate([obs, extras.astype(np.float32)]), reward, terminated, truncated, info
