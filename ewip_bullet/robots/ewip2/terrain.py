"""Terrain for the two-wheeled robot in PyBullet: flat ground, slopes, side slopes, rough ground and a step.

A terrain is a frozen, checked spec (SI units, angles in radians); :func:`build` puts it into an
:class:`~.sim.EWIP2Sim`'s world in place of its flat plane, :func:`start_state` gives a state resting on it and
each family's ``draw(rng, difficulty)`` draws one per episode, ``difficulty`` in [0, 1] widening the range a
curriculum can raise (:func:`draw` picks the family too). The robot starts at the origin facing +x (the path).

=============  ======================  ===========================================  =================================
spec           parameter               meaning                                      ``draw`` at difficulty d
=============  ======================  ===========================================  =================================
``Flat``       —                       the sim's own plane                          —
``Slope``      ``angle`` [rad]         incline along the path: the ground rises      |angle| ~ U[0, d · 10°], sign
                                       toward +x when > 0 (uphill ahead); an         ±1 (up or down) at random
                                       infinite plane through the origin
``SideSlope``  ``angle`` [rad]         incline across the path: the ground rises     as ``Slope``
                                       toward +y (the robot's left) when > 0
``Rough``      ``amplitude`` [m]       bumps: heights in [−amplitude, amplitude],    amplitude ~ U[0, d · 2 cm],
               ``wavelength`` [m]      smooth between random knots every             wavelength ~ U[0.2, 0.5] m,
               ``seed`` (int)          ``wavelength / 2``; a GEOM_HEIGHTFIELD of    a fresh seed
                                       :data:`ROUGH_SIZE` at :data:`ROUGH_SPACING`,
                                       flat within :data:`ROUGH_FLAT_RADIUS` of
                                       the start
``Step``       ``height`` [m]          a step up across the path (a box of that      height ~ U[2 cm, 2 + d · 3 cm],
               ``distance`` [m]        height), its edge ``distance`` ahead of the   distance ~ U[0.3, 0.6] m
                                       start (at x = distance)
=============  ======================  ===========================================  =================================

Every ground body gets the robot's ground friction (``side.ground_friction``), no restitution and no rolling or
spinning friction: the contact settings of :class:`~.sim.EWIP2Sim`'s plane, so Flat is exactly the sim's world.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Union

import numpy as np
import pybullet

from ... import schema
from .params import EWIP2Params
from .sim import STATE_NAMES, EWIP2Sim, check_state

__all__ = ["Flat", "Slope", "SideSlope", "Rough", "Step", "Terrain", "FAMILIES", "build", "put_on", "draw",
           "start_state", "ground_height", "MAX_SLOPE", "ROUGH_SIZE", "ROUGH_SPACING", "ROUGH_FLAT_RADIUS"]

#: The largest |angle| a curriculum draws for ``Slope`` and ``SideSlope`` (issue 35) [rad].
MAX_SLOPE = math.radians(10.0)
#: The largest rough-ground amplitude drawn [m], and the step heights drawn [m].
MAX_ROUGH_AMPLITUDE = 0.02
STEP_HEIGHT_RANGE = (0.02, 0.05)
#: The heightfield's extent (x from −1 m, y centred) [m] and grid spacing [m]: 2 cm resolves 0.1 m wavelengths.
ROUGH_SIZE = (7.0, 3.0)
ROUGH_SPACING = 0.02
#: Radius [m] around the start where the rough ground is flat, so the robot starts resting at rest height.
ROUGH_FLAT_RADIUS = 0.25
_ROUGH_X0 = -1.0
#: The step box's length along the path and its width [m].
_STEP_SIZE = (10.0, 10.0)
_I = {name: i for i, name in enumerate(STATE_NAMES)}


def _angle(value, where: str) -> float:
    return float(schema.number(value, where, lo=-math.radians(45), hi=math.radians(45)))


@dataclass(frozen=True)
class Flat:
    """Flat ground: the sim's own plane at z = 0."""

    def ground(self, x: float, y: float) -> float:
        """The ground's height [m] under (x, y)."""
        return 0.0


@dataclass(frozen=True)
class Slope:
    """An incline along the path: ``angle`` [rad] in [−45°, 45°], > 0 rising toward +x (uphill ahead)."""

    angle: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "angle", _angle(self.angle, "Slope.angle"))

    def ground(self, x: float, y: float) -> float:
        return x * math.tan(self.angle)

    @classmethod
    def draw(cls, rng: np.random.Generator, difficulty: float) -> "Slope":
        """|angle| uniform in [0, difficulty · :data:`MAX_SLOPE`], up or down at random."""
        d = _difficulty(difficulty)
        return cls(float(rng.choice([-1.0, 1.0]) * rng.uniform(0.0, d * MAX_SLOPE)))


@dataclass(frozen=True)
class SideSlope:
    """An incline across the path: ``angle`` [rad] in [−45°, 45°], > 0 rising toward +y (the robot's left)."""

    angle: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "angle", _angle(self.angle, "SideSlope.angle"))

    def ground(self, x: float, y: float) -> float:
        return y * math.tan(self.angle)

    @classmethod
    def draw(cls, rng: np.random.Generator, difficulty: float) -> "SideSlope":
        """As :meth:`Slope.draw`."""
        d = _difficulty(difficulty)
        return cls(float(rng.choice([-1.0, 1.0]) * rng.uniform(0.0, d * MAX_SLOPE)))


@dataclass(frozen=True)
class Rough:
    """Rough ground: heights in [−amplitude, amplitude] [m] (≤ 0.1 m), smooth between random knots every
    ``wavelength / 2`` [m] (in [0.04, 2] m), from ``seed`` (an integer ≥ 0); flat near the start."""

    amplitude: float = 0.01
    wavelength: float = 0.3
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "amplitude", float(schema.number(self.amplitude, "Rough.amplitude", lo=0.0, hi=0.1)))
        object.__setattr__(self, "wavelength",
                           float(schema.number(self.wavelength, "Rough.wavelength", lo=2 * ROUGH_SPACING, hi=2.0)))
        object.__setattr__(self, "seed", int(schema.number(self.seed, "Rough.seed", integer=True, lo=0)))

    def heights(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The heightfield: grid x (nx,), y (ny,) [m] and heights (ny, nx) [m]."""
        nx, ny = (int(round(s / ROUGH_SPACING)) + 1 for s in ROUGH_SIZE)
        x = _ROUGH_X0 + ROUGH_SPACING * np.arange(nx)
        y = ROUGH_SPACING * (np.arange(ny) - (ny - 1) / 2)
        knot = self.wavelength / 2
        rng = np.random.default_rng(self.seed)
        kx = np.arange(x[0], x[-1] + 2 * knot, knot)
        ky = np.arange(y[0], y[-1] + 2 * knot, knot)
        knots = rng.uniform(-1.0, 1.0, size=(len(ky), len(kx)))
        z = _smooth_interpolate(knots, (y - ky[0]) / knot, (x - kx[0]) / knot)
        # Scaled so the largest bump is the amplitude; the cosine blend never overshoots the knots.
        z *= self.amplitude / max(np.max(np.abs(z)), 1e-12)
        r = np.hypot(x[None, :], y[:, None])
        fade = np.clip((r - ROUGH_FLAT_RADIUS) / ROUGH_FLAT_RADIUS, 0.0, 1.0)
        return x, y, z * (0.5 - 0.5 * np.cos(math.pi * fade))

    def ground(self, x: float, y: float) -> float:
        """The heightfield's height [m] under (x, y), bilinear between its grid points (0 outside)."""
        gx, gy, z = self.heights()
        if not (gx[0] <= x <= gx[-1] and gy[0] <= y <= gy[-1]):
            return 0.0
        i = min(int((x - gx[0]) / ROUGH_SPACING), len(gx) - 2)
        j = min(int((y - gy[0]) / ROUGH_SPACING), len(gy) - 2)
        u, w = (x - gx[i]) / ROUGH_SPACING, (y - gy[j]) / ROUGH_SPACING
        return float((1 - w) * ((1 - u) * z[j, i] + u * z[j, i + 1]) + w * ((1 - u) * z[j + 1, i] + u * z[j + 1, i + 1]))

    @classmethod
    def draw(cls, rng: np.random.Generator, difficulty: float) -> "Rough":
        """amplitude uniform in [0, difficulty · 2 cm], wavelength in [0.2, 0.5] m, a fresh seed."""
        d = _difficulty(difficulty)
        return cls(float(rng.uniform(0.0, d * MAX_ROUGH_AMPLITUDE)), float(rng.uniform(0.2, 0.5)),
                   int(rng.integers(0, 2**31 - 1)))


@dataclass(frozen=True)
class Step:
    """A step up of ``height`` [m] (in (0, 0.2]) across the path, its edge ``distance`` [m] (> 0.15, clear of the
    resting wheels) ahead of the start."""

    height: float = 0.04
    distance: float = 0.5

    def __post_init__(self) -> None:
        object.__setattr__(self, "height", float(schema.number(self.height, "Step.height", lo=0.0, hi=0.2, lo_open=True)))
        object.__setattr__(self, "distance",
                           float(schema.number(self.distance, "Step.distance", lo=0.15, hi=_STEP_SIZE[0], lo_open=True)))

    def ground(self, x: float, y: float) -> float:
        return self.height if x >= self.distance else 0.0

    @classmethod
    def draw(cls, rng: np.random.Generator, difficulty: float) -> "Step":
        """height uniform in [2 cm, 2 + difficulty · 3 cm], distance in [0.3, 0.6] m."""
        d = _difficulty(difficulty)
        lo, hi = STEP_HEIGHT_RANGE
        return cls(float(rng.uniform(lo, lo + d * (hi - lo))), float(rng.uniform(0.3, 0.6)))


Terrain = Union[Flat, Slope, SideSlope, Rough, Step]
#: The families :func:`draw` picks from, by name.
FAMILIES = {"slope": Slope, "side_slope": SideSlope, "rough": Rough, "step": Step}


def _difficulty(difficulty) -> float:
    return float(schema.number(difficulty, "difficulty", lo=0.0, hi=1.0))


def _check_terrain(terrain) -> None:
    if not isinstance(terrain, (Flat, Slope, SideSlope, Rough, Step)):
        raise TypeError(f"terrain must be Flat, Slope, SideSlope, Rough or Step, got {type(terrain).__name__}")


def _smooth_interpolate(knots: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """``knots`` (a grid) at fractional indices ``rows`` × ``cols``, blended with a cosine between neighbours:
    smooth slopes at the knots and every value within the knots' range."""
    r0, c0 = np.floor(rows).astype(int), np.floor(cols).astype(int)
    wr = (0.5 - 0.5 * np.cos(math.pi * (rows - r0)))[:, None]
    wc = (0.5 - 0.5 * np.cos(math.pi * (cols - c0)))[None, :]
    a, b = knots[np.ix_(r0, c0)], knots[np.ix_(r0, c0 + 1)]
    c, d = knots[np.ix_(r0 + 1, c0)], knots[np.ix_(r0 + 1, c0 + 1)]
    return (1 - wr) * ((1 - wc) * a + wc * b) + wr * ((1 - wc) * c + wc * d)


def draw(rng: np.random.Generator, difficulty: float, families=tuple(FAMILIES)) -> Terrain:
    """A terrain of a family picked uniformly from ``families`` (names of :data:`FAMILIES`), drawn at ``difficulty``."""
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    unknown = [f for f in families if f not in FAMILIES]
    if unknown or not families:
        raise ValueError(f"families must be a non-empty selection of {sorted(FAMILIES)}, got {list(families)!r}")
    return FAMILIES[families[int(rng.integers(len(families)))]].draw(rng, difficulty)


def ground_height(terrain: Terrain, x: float, y: float) -> float:
    """The terrain's surface height [m] under the world point (x, y)."""
    _check_terrain(terrain)
    return terrain.ground(float(x), float(y))


def _contact(client_id: int, body: int, params: EWIP2Params) -> int:
    # EWIP2Sim's plane's contact settings: the ground's friction, no restitution, no rolling or spinning friction.
    pybullet.changeDynamics(body, -1, lateralFriction=params.side.ground_friction, restitution=0.0,
                            rollingFriction=0.0, spinningFriction=0.0, physicsClientId=client_id)
    return body


def build(client_id: int, terrain: Terrain, params: EWIP2Params = EWIP2Params()) -> list[int]:
    """Add ``terrain``'s ground bodies to the PyBullet world ``client_id``; returns their body ids.

    The ground has ``params``' ground friction and the sim's contact settings. :func:`put_on` replaces an
    :class:`~.sim.EWIP2Sim`'s flat plane with it.
    """
    _check_terrain(terrain)
    if not isinstance(params, EWIP2Params):
        raise TypeError(f"params must be an EWIP2Params, got {type(params).__name__}")
    c = client_id
    plane = pybullet.createCollisionShape(pybullet.GEOM_PLANE, physicsClientId=c)
    if isinstance(terrain, (Flat, Step)):
        bodies = [pybullet.createMultiBody(0, plane, physicsClientId=c)]
        if isinstance(terrain, Step):
            half = [_STEP_SIZE[0] / 2, _STEP_SIZE[1] / 2, terrain.height / 2]
            box = pybullet.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half, physicsClientId=c)
            bodies.append(pybullet.createMultiBody(0, box, -1, [terrain.distance + half[0], 0.0, half[2]],
                                                   physicsClientId=c))
    elif isinstance(terrain, (Slope, SideSlope)):
        # The plane's normal tilted: about −y by the angle (rising toward +x), or about +x (rising toward +y).
        euler = [0.0, -terrain.angle, 0.0] if isinstance(terrain, Slope) else [terrain.angle, 0.0, 0.0]
        bodies = [pybullet.createMultiBody(0, plane, -1, [0.0, 0.0, 0.0], pybullet.getQuaternionFromEuler(euler),
                                           physicsClientId=c)]
    else:
        bodies = [_build_heightfield(c, terrain)]
    return [_contact(c, b, params) for b in bodies]


def _build_heightfield(client_id: int, terrain: Rough) -> int:
    x, y, z = terrain.heights()
    shape = pybullet.createCollisionShape(
        pybullet.GEOM_HEIGHTFIELD, meshScale=[ROUGH_SPACING, ROUGH_SPACING, 1.0],
        heightfieldData=z.ravel().tolist(), numHeightfieldRows=len(x), numHeightfieldColumns=len(y),
        physicsClientId=client_id)
    # Bullet centres a heightfield on its grid's middle and halfway between its lowest and highest points.
    centre = [(x[0] + x[-1]) / 2, (y[0] + y[-1]) / 2, (float(z.min()) + float(z.max())) / 2]
    return pybullet.createMultiBody(0, shape, -1, centre, physicsClientId=client_id)


def put_on(sim: EWIP2Sim, terrain: Terrain) -> list[int]:
    """Replace ``sim``'s ground by ``terrain``'s (:func:`build`); ``sim.ground_id`` becomes its first body and
    ``sim.terrain_ids`` all of them. Reset the sim to a :func:`start_state` afterwards."""
    _check_terrain(terrain)
    if not isinstance(sim, EWIP2Sim):
        raise TypeError(f"sim must be an EWIP2Sim, got {type(sim).__name__}")
    for body in getattr(sim, "terrain_ids", [sim.ground_id]):
        pybullet.removeBody(body, physicsClientId=sim.client_id)
    sim.terrain_ids = build(sim.client_id, terrain, sim.params)
    sim.ground_id = sim.terrain_ids[0]
    return sim.terrain_ids


def start_state(terrain: Terrain, params: EWIP2Params = EWIP2Params(), h: float | None = None) -> np.ndarray:
    """The robot at rest at the origin facing +x, both legs at ``h`` (default: nominal), resting on ``terrain``.

    On a slope the wheels stand on the incline, square to it, with the legs upright (θ = 0): the wheel-centre
    midpoint is at height R / cos(angle). On a side slope the wheels stand square to the incline, so the body
    rolls with it (roll = angle, left side up when > 0) until the legs level it. Elsewhere it is the flat rest
    state (the rough ground is flat at the start; the step is ahead).
    """
    _check_terrain(terrain)
    side = params.side
    h = side.link_length_nominal if h is None else float(schema.number(h, "h", lo=side.link_length_min,
                                                                       hi=side.link_length_max))
    s = np.zeros(len(STATE_NAMES))
    s[_I["l_l"]] = s[_I["l_r"]] = h
    s[_I["z"]] = side.wheel_radius
    if isinstance(terrain, (Slope, SideSlope)):
        s[_I["z"]] = side.wheel_radius / math.cos(terrain.angle)
    if isinstance(terrain, SideSlope):
        s[_I["roll"]] = terrain.angle
    return check_state(s, params)
