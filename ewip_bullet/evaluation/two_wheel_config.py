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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Union

from ..limits import MAX_VIDEO_SIDE
from ..media.video import slugify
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
    config = parse_dataclass(TwoWheelConfig, load_yaml_file(path, "evaluation config"), str(path), top=True)
    unknown = [name for name in config.suite if name not in FAMILIES]
    if unknown:
        raise ValueError(f"{path}: suite names {unknown}, not command families; the families are {list(FAMILIES)}")
    if len(set(config.suite)) != len(config.suite):
        raise ValueError(f"{path}: suite names a family twice: {list(config.suite)}")
    if not config.suite and config.path is None:
        raise ValueError(f"{path}: nothing to run (an empty suite and no path)")
    files: dict[str, str] = {}
    for i, spec in enumerate(config.controllers):
        slug = slugify(spec.name).lower()  # the logs, figures and videos are named after it
        if slug in files:
            raise ValueError(f"{path}: controller names {files[slug]!r} and {spec.name!r} give the same file name "
                             f"({slug}); rename one")
        files[slug] = spec.name
        _check_options(spec, f"{path}: controllers[{i}]")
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
        controller.name = spec.name
        out.append(controller)
    return out
