"""The two-wheeled robot's evaluation config (``eval/two_wheel.yaml``): which controllers, which command families,
which path, which engine, and the videos.

A config names its robot, ``robot: ewip2``; the planar configs (``eval/paper.yaml`` and the others) leave the key
out. ``ewip eval`` reads that key (:func:`config_robot`) to choose the evaluation. Every other key is checked
against its declared type and range; an unknown key or a bad value is an error that names it
(``two_wheel.yaml: path.speed must be a number in (0, 1], got 2``).

This module imports neither the model nor the controllers (they derive the 3D model, seconds): ``ewip eval`` reads
any config through it. :func:`build_controllers` imports them. The YAML and its checks are :mod:`ewip_bullet.schema`'s,
as every config's.
"""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Union

from ..limits import MAX_VIDEO_SIDE
from ..media.video import slugify
from ..robots.ewip2 import terrain
from ..robots.ewip2.commands import command_suite
from ..robots.ewip2.params import EWIP2Params
from ..schema import load_yaml_file, parse_dataclass
from .config import ENGINES

__all__ = ["ROBOT", "MIN_DURATION", "CONTROLLER_KINDS", "FAMILIES", "PATH_SHAPES", "ControllerSpec", "PathSpec", "VideoSpec",
           "TwoWheelConfig", "config_robot", "load_two_wheel_config", "build_controllers"]

#: The ``robot`` key's value that makes a config the two-wheeled robot's.
ROBOT = "ewip2"
#: The controller kinds: :mod:`~ewip_bullet.robots.ewip2.control`'s classes, and a trained policy folder of the
#: velocity task (:class:`~ewip_bullet.robots.ewip2.learning.VelocityPolicy`).
CONTROLLER_KINDS = ("lqr", "mpc", "policy")
#: A ``policy`` controller's options: its folder (required) and what runs its actor (``torch`` or ``onnx``).
POLICY_OPTIONS = ("path", "backend")
#: A controller's slope estimate: none, or :class:`~ewip_bullet.robots.ewip2.terrain_limits.IMUSlopeCompensation`.
SLOPE_ESTIMATES = ("none", "imu")
#: The terrain kinds of a terrain evaluation (:mod:`ewip_bullet.robots.ewip2.terrain`'s).
TERRAIN_KINDS = ("flat", "slope", "side_slope", "rough", "step")
#: The command families of :func:`~ewip_bullet.robots.ewip2.commands.command_suite`, in its order.
FAMILIES = tuple(command_suite(EWIP2Params()))
#: The paths a config may name.
PATH_SHAPES = ("figure_eight",)
#: The shortest run [s] ``ewip eval --duration`` may cut to (a few 10 ms control periods: every run has instants).
MIN_DURATION = 0.05
#: What a controller's ``options`` may not set: the evaluation gives the command source and the robot.
_NOT_OPTIONS = ("self", "commands", "params", "limits")


@dataclass(frozen=True)
class ControllerSpec:
    """One controller: ``kind`` ``lqr`` or ``mpc``, with ``options`` the keyword arguments of its class
    (``{horizon: 25, q: [...]}``); or ``policy``, a policy trained on ``EWIP2-Velocity-v0`` / ``-EH-v0``, with
    ``options`` ``{path: <policy folder>, backend: torch | onnx}``."""

    name: str = field(metadata={"non_empty": True})
    kind: str = field(metadata={"choices": CONTROLLER_KINDS})
    options: dict = field(default_factory=dict)
    #: ``imu``: the slope estimated from the IMU and fed forward (IMUSlopeCompensation).
    slope: str = field(default="none", metadata={"choices": SLOPE_ESTIMATES})
    #: On a step, the scripted jump at its edge on top (JumpingController; the edge is told).
    jump: bool = False


@dataclass(frozen=True)
class PathSpec:
    """The path followed by pure pursuit (:class:`~ewip_bullet.robots.ewip2.path.PurePursuit`): its shape and size
    [m] (the figure eight's half-width, its lobes' tightest radius), waypoints, speed [m/s], lookahead [m], body
    height [m] (``null``: the legs' nominal length), the speed's ramp from rest [s] and the laps driven."""

    shape: str = field(default="figure_eight", metadata={"choices": PATH_SHAPES})
    size: float = field(default=1.0, metadata={"lo": 0.1, "hi": 20.0})
    points: int = field(default=400, metadata={"lo": 8, "hi": 100_000})
    speed: float = field(default=0.4, metadata={"lo": 0.0, "lo_open": True, "hi": 1.0})
    lookahead: float = field(default=0.25, metadata={"lo": 0.0, "lo_open": True, "hi": 5.0})
    height: Union[float, None] = None
    ramp_time: float = field(default=1.0, metadata={"lo": 0.0, "hi": 60.0})
    laps: float = field(default=1.0, metadata={"lo": 0.0, "lo_open": True, "hi": 20.0})


@dataclass(frozen=True)
class VideoSpec:
    """The chase-camera MP4 of each controller's path (``enabled: false`` or ``ewip eval --no-video``: none)."""

    enabled: bool = True
    fps: float = field(default=30.0, metadata={"lo": 1.0, "hi": 120.0})
    width: int = field(default=640, metadata={"lo": 16, "hi": MAX_VIDEO_SIDE})
    height: int = field(default=480, metadata={"lo": 16, "hi": MAX_VIDEO_SIDE})


@dataclass(frozen=True)
class TwoWheelConfig:
    """The whole evaluation: every controller on each family of ``suite`` and on ``path`` (``null``: none)."""

    robot: str = field(metadata={"choices": (ROBOT,)})
    controllers: tuple[ControllerSpec, ...] = field(metadata={"non_empty": True})
    suite: tuple[str, ...] = FAMILIES
    path: Union[PathSpec, None] = PathSpec()
    engine: str = field(default="pybullet", metadata={"choices": ENGINES})
    physics_dt: float = field(default=1e-3, metadata={"lo": 1e-4, "hi": 0.01})
    video: VideoSpec = VideoSpec()


@dataclass(frozen=True)
class TerrainSpec:
    """One terrain of a terrain evaluation: ``kind`` and its parameters (:mod:`ewip_bullet.robots.ewip2.terrain`'s
    dataclasses, angles in degrees here): ``angle_deg`` (slope, side_slope: > 0 rises ahead / to the left),
    ``amplitude`` and ``wavelength`` [m] (rough: a fresh heightfield per seed), ``height`` and ``distance`` [m]
    (step: its height and its edge ahead of the start)."""

    name: str = field(metadata={"non_empty": True})
    kind: str = field(metadata={"choices": TERRAIN_KINDS})
    angle_deg: float = field(default=0.0, metadata={"lo": -30.0, "hi": 30.0})
    amplitude: float = field(default=0.02, metadata={"lo": 0.0, "hi": 0.1})
    wavelength: float = field(default=0.3, metadata={"lo": 0.04, "hi": 2.0})
    height: float = field(default=0.04, metadata={"lo": 0.0, "lo_open": True, "hi": 0.2})
    distance: float = field(default=0.6, metadata={"lo": 0.15, "lo_open": True, "hi": 5.0})

    def build(self, seed: int):
        """The terrain of run ``seed`` (only the rough ground differs between seeds)."""
        angle = math.radians(self.angle_deg)
        return {"flat": lambda: terrain.Flat(), "slope": lambda: terrain.Slope(angle),
                "side_slope": lambda: terrain.SideSlope(angle),
                "rough": lambda: terrain.Rough(self.amplitude, self.wavelength, int(seed)),
                "step": lambda: terrain.Step(self.height, self.distance)}[self.kind]()


@dataclass(frozen=True)
class HeldOutCommands:
    """The commands of the terrain runs: a :class:`~ewip_bullet.robots.ewip2.commands.CommandFamily` with these
    fields, run ``k`` drawing its schedule from seed ``seed_base + k`` (seeds no training run draws from). On a
    step the command is a drive straight at ``step_speed`` [m/s] (after 1 s at rest) for ``step_duration`` s."""

    duration: float = field(default=8.0, metadata={"lo": 2.0, "hi": 60.0})
    v_max: float = field(default=0.4, metadata={"lo": 0.0, "hi": 1.0})
    omega_max: float = field(default=0.8, metadata={"lo": 0.0, "hi": 2.0})
    h_span: float = field(default=0.04, metadata={"lo": 0.0, "hi": 0.1})
    seed_base: int = field(default=30000, metadata={"lo": 0})
    step_speed: float = field(default=0.3, metadata={"lo": 0.05, "hi": 1.0})
    step_duration: float = field(default=6.0, metadata={"lo": 2.0, "hi": 30.0})


@dataclass(frozen=True)
class TerrainSuccess:
    """What a terrain run must do to succeed: no fall, and on the command runs the RMS errors of v [m/s] and ω
    [rad/s] within these (on a step: climbed, the wheels on top 0.2 m past the edge)."""

    rms_v: float = field(default=0.15, metadata={"lo": 0.0, "lo_open": True})
    rms_omega: float = field(default=0.3, metadata={"lo": 0.0, "lo_open": True})


@dataclass(frozen=True)
class TerrainEvalConfig:
    """A terrain evaluation: every controller on each terrain, ``seeds`` runs each (held-out commands; a fresh
    rough ground per seed), in PyBullet; a chase-camera video per terrain of ``video_controller`` (default: the
    first) on seed 0."""

    robot: str = field(metadata={"choices": (ROBOT,)})
    controllers: tuple[ControllerSpec, ...] = field(metadata={"non_empty": True})
    terrains: tuple[TerrainSpec, ...] = field(metadata={"non_empty": True})
    commands: HeldOutCommands = HeldOutCommands()
    success: TerrainSuccess = TerrainSuccess()
    seeds: int = field(default=8, metadata={"lo": 1, "hi": 200})
    physics_dt: float = field(default=1e-3, metadata={"lo": 1e-4, "hi": 0.01})
    video: VideoSpec = VideoSpec()
    video_controller: Union[str, None] = None

    engine = "pybullet"   # terrain is PyBullet's


def config_robot(path: str | Path) -> str | None:
    """The ``robot`` a config names (``None``: none, a planar config); an unreadable file is ``None`` too, for
    the planar loader to name what is wrong with it."""
    try:
        data = load_yaml_file(Path(path), "evaluation config")
    except (OSError, ValueError):
        return None
    robot = data.get("robot") if isinstance(data, dict) else None
    return robot if isinstance(robot, str) else None


def load_two_wheel_config(path: str | Path) -> TwoWheelConfig:
    """Read and check a two-wheeled evaluation config; a ``ValueError`` names the file and the key that is wrong."""
    path = Path(path)
    data = load_yaml_file(path, "evaluation config")
    if isinstance(data, dict) and "terrains" in data:
        return _load_terrain_config(data, path)
    config = parse_dataclass(TwoWheelConfig, data, str(path), top=True)
    jumping = [c.name for c in config.controllers if c.jump]
    if jumping:
        raise ValueError(f"{path}: jump is the scripted jump at a step of a terrain evaluation (terrains:); "
                         f"{jumping} have it here")
    unknown = [name for name in config.suite if name not in FAMILIES]
    if unknown:
        raise ValueError(f"{path}: suite names {unknown}, not command families; the families are {list(FAMILIES)}")
    if len(set(config.suite)) != len(config.suite):
        raise ValueError(f"{path}: suite names a family twice: {list(config.suite)}")
    if not config.suite and config.path is None:
        raise ValueError(f"{path}: nothing to run (an empty suite and no path)")
    _check_controllers(config, path)
    return config


def _check_controllers(config, path: Path) -> None:
    files: dict[str, str] = {}
    for i, spec in enumerate(config.controllers):
        slug = slugify(spec.name).lower()  # the logs, figures and videos are named after it
        if slug in files:
            raise ValueError(f"{path}: controller names {files[slug]!r} and {spec.name!r} give the same file name "
                             f"({slug}); rename one")
        files[slug] = spec.name
        _check_options(spec, f"{path}: controllers[{i}]")
        if spec.kind == "policy" and (spec.slope != "none" or spec.jump):
            raise ValueError(f"{path}: controllers[{i}] ({spec.name}): slope and jump wrap the model-based "
                             f"controllers, not a policy")


def _load_terrain_config(data: dict, path: Path) -> TerrainEvalConfig:
    """A two-wheeled config with ``terrains``: the terrain evaluation's, checked as the other."""
    config = parse_dataclass(TerrainEvalConfig, data, str(path), top=True)
    _check_controllers(config, path)
    names = [t.name for t in config.terrains]
    slugs = [slugify(n).lower() for n in names]
    if len(set(slugs)) != len(slugs):
        raise ValueError(f"{path}: terrains need distinct names (their files are named after them), got {names}")
    if config.video_controller is not None and config.video_controller not in [c.name for c in config.controllers]:
        raise ValueError(f"{path}: video_controller {config.video_controller!r} names no controller; the controllers "
                         f"are {[c.name for c in config.controllers]}")
    return config


def _controller_class(kind: str):
    from ..robots.ewip2 import control  # imported on use: it imports the symbolic model (sympy)

    return {"lqr": control.LQRVelocityController, "mpc": control.MPCVelocityController}[kind]


def _check_options(spec: ControllerSpec, where: str) -> None:
    """Options must be keyword arguments of the controller's class, other than what the evaluation gives it (a
    policy's: :data:`POLICY_OPTIONS`, its folder required)."""
    if spec.kind == "policy":
        unknown = sorted(set(spec.options) - set(POLICY_OPTIONS))
        if unknown:
            raise ValueError(f"{where} ({spec.name}): unknown option(s) {unknown} for kind policy; "
                             f"allowed: {list(POLICY_OPTIONS)}")
        if not isinstance(spec.options.get("path"), str) or not spec.options["path"]:
            raise ValueError(f"{where} ({spec.name}): kind policy needs options.path, the policy folder")
        return
    allowed = set(inspect.signature(_controller_class(spec.kind)).parameters) - set(_NOT_OPTIONS)
    unknown = sorted(set(spec.options) - allowed)
    if unknown:
        raise ValueError(f"{where} ({spec.name}): unknown option(s) {unknown} for kind {spec.kind}; "
                         f"allowed: {sorted(allowed)}")


def _load_velocity_policy(spec: ControllerSpec, params: EWIP2Params):
    """A ``policy`` controller's folder, loaded; one trained on another task is refused by name."""
    from ..controllers.policy import is_velocity_policy, load_policy  # imported on use: torch

    path = Path(spec.options["path"])
    try:
        controller = load_policy(path, params=params, backend=spec.options.get("backend", "torch"))
    except (FileNotFoundError, ValueError) as err:
        raise ValueError(f"controller {spec.name!r}: {err}") from err
    if not is_velocity_policy(controller.meta):
        raise ValueError(f"controller {spec.name!r}: {path} was trained on {controller.meta.get('env_id')!r}, not "
                         f"the two-wheeled velocity task (EWIP2-Velocity-v0 / -EH-v0)")
    return controller


def build_controllers(config: TwoWheelConfig, params: EWIP2Params = EWIP2Params()) -> list:
    """The config's controllers for ``params``, each named as the config names it (the first run sets its command
    source: the first family's schedule until then). Bad options are a ``ValueError`` naming the controller."""
    placeholder = command_suite(params)["hold"]
    out = []
    for spec in config.controllers:
        if spec.kind == "policy":
            controller = _load_velocity_policy(spec, params)
            controller.commands = placeholder
        else:
            try:
                controller = _controller_class(spec.kind)(placeholder, params, **spec.options)
            except (TypeError, ValueError) as err:
                raise ValueError(f"controller {spec.name!r}: bad options {spec.options}: {err}") from err
        if spec.slope == "imu":
            from ..robots.ewip2.terrain_limits import IMUSlopeCompensation  # on use, as _controller_class: sympy

            controller = IMUSlopeCompensation(controller)
        controller.name = spec.name
        out.append(controller)
    return out
