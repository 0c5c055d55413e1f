"""The evaluation config (``eval/paper.yaml``): what to compare, on which trajectory, and how.

Every key is checked against its declared type; an unknown key or a wrong type is an error
that names the field (``video.fps must be a number, got 'thirty'``).

Relative policy paths resolve against the config's ``policy_root`` when it sets one (itself
relative to the config file), else against ``policy_root=`` given to :func:`load_eval_config`
(``ewip eval --policy-root``), else the current working directory. So a copy of
``eval/paper.yaml`` placed anywhere works when ``ewip eval`` runs from the repository root, or
from anywhere with ``--policy-root`` pointing at it.
"""

from __future__ import annotations

import inspect
import json
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Union

import numpy as np

from ..envs import JUMP_ENV_ID
from ..envs.jump import StepTerrain
from ..envs.wrappers import check_wrapper_specs
from ..limits import MAX_VIDEO_SIDE
from ..schema import check_value, load_yaml_file, parse_dataclass, require_known_keys
from ..trajectory import PAPER_TRAJECTORY, ReferenceFamily, Trajectory, paper_trajectory
from .robustness import RobustnessSpec, scenario

__all__ = ["ControllerSpec", "VideoSpec", "HeatmapSpec", "RobustnessSpec", "EvalConfig", "load_eval_config",
           "build_controllers", "CONTROLLER_KINDS"]

#: The controller kinds and the class each builds (options are its keyword arguments).
CONTROLLER_KINDS = ("mpc", "lqr", "policy", "jump")


@dataclass(frozen=True)
class ControllerSpec:
    """One controller of the comparison: ``kind`` is ``mpc``, ``lqr``, ``policy`` (needs ``path``) or
    ``jump`` (the LQR with a scripted jump, for a config with a ``terrain``); ``options`` are keyword
    arguments of its constructor (``{preview: false}`` for the paper's MPC)."""

    name: str
    kind: str
    path: Union[str, None] = None
    options: dict = field(default_factory=dict)


@dataclass(frozen=True)
class VideoSpec:
    enabled: bool = True
    fps: float = 30.0
    width: int = 640
    height: int = 480
    workers: int = 2


@dataclass(frozen=True)
class HeatmapSpec:
    """Figs. 10–11. ``controllers``: the names to map beside the MPC; empty: the best policy of the run
    (lowest RMS error among those that did not fall). See :func:`~ewip_bullet.evaluation.heatmap_lineup`."""

    enabled: bool = True
    controllers: tuple = ()
    grid: int = 15
    theta_range: tuple[float, float] = (-0.3, 0.3)
    x_range: tuple[float, float] = (-0.3, 0.3)
    theta_dot_range: tuple[float, float] = (-1.5, 1.5)


@dataclass(frozen=True)
class EvalConfig:
    controllers: tuple[ControllerSpec, ...]
    trajectory: Trajectory = PAPER_TRAJECTORY
    physics_dt: float = 1e-3
    #: The physics every rollout runs in: ``pybullet`` or ``mujoco`` (the same URDF; sim-to-sim).
    engine: str = "pybullet"
    policy_root: Union[str, None] = None
    video: VideoSpec = VideoSpec()
    heatmaps: HeatmapSpec = HeatmapSpec()
    robustness: RobustnessSpec = RobustnessSpec()
    #: ``EWIP-Jump-v0``'s step (a :class:`~ewip_bullet.envs.jump.StepTerrain`): every rollout runs in that world.
    terrain: Any = None


#: The engines an evaluation can run in.
ENGINES = ("pybullet", "mujoco")


# ------------------------------------------------------------------------------ checking
def _trajectory_from(data: Any, where: str) -> Trajectory:
    if data == "paper":
        return PAPER_TRAJECTORY
    if isinstance(data, dict) and data and set(data) <= {"hold", "move", "distance"}:
        return paper_trajectory(**{k: check_value(v, float, f"{where}.{k}") for k, v in data.items()})
    if isinstance(data, dict) and set(data) == {"waypoints"}:
        return Trajectory.from_waypoints(data["waypoints"], name="custom")
    if isinstance(data, dict) and set(data) <= {"sampled", "seed"} and "sampled" in data:
        family = ReferenceFamily(**{k: tuple(v) if isinstance(v, list) else v for k, v in (data["sampled"] or {}).items()})
        return family.sample(np.random.default_rng(check_value(data.get("seed", 0), int, f"{where}.seed")), name="sampled")
    raise ValueError(f"{where}: trajectory must be 'paper', {{hold, move, distance}}, {{waypoints: [[t, x, z], ...]}} "
                     f"or {{sampled: {{ReferenceFamily fields}}, seed: N}}")


def _check_scenarios(scenarios: tuple, where: str) -> tuple:

    out = []
    for i, sc in enumerate(scenarios):
        if isinstance(sc, str):
            scenario(sc)  # raises on an unknown name
            out.append(sc)
        elif isinstance(sc, dict) and set(sc) == {"name", "wrappers"} and isinstance(sc["name"], str):
            check_wrapper_specs(sc["wrappers"], f"{where}[{i}].wrappers")
            out.append(sc)
        else:
            raise ValueError(f"{where}[{i}]: a scenario is a name or {{name: ..., wrappers: [...]}}, got {sc!r}")
    return tuple(out)


def load_eval_config(path: str | Path, policy_root: str | Path | None = None) -> EvalConfig:
    """Read an evaluation config; relative policy paths resolve as the module docstring says."""
    path = Path(path)
    data = load_yaml_file(path, "evaluation config")
    require_known_keys(data, (f.name for f in fields(EvalConfig)), str(path))
    if not isinstance(data.get("controllers"), list) or not data["controllers"]:
        raise ValueError(f"{path}: 'controllers' must list at least one controller")
    if data.get("policy_root") is not None:
        root = path.resolve().parent / check_value(data["policy_root"], str, f"{path}: policy_root")
    else:
        root = Path(policy_root) if policy_root is not None else Path.cwd()
    specs = []
    for i, c in enumerate(data["controllers"]):
        where = f"{path}: controllers[{i}]"
        spec = parse_dataclass(ControllerSpec, c, where)
        if spec.kind not in CONTROLLER_KINDS:
            raise ValueError(f"{where}.kind must be one of {CONTROLLER_KINDS}, got {spec.kind!r}")
        _check_options(spec, where)
        if spec.kind == "policy":
            if not spec.path:
                raise ValueError(f"{where} ({spec.name}) is a policy but has no 'path'")
            spec = ControllerSpec(spec.name, spec.kind, str((root / spec.path).resolve()), spec.options)
        elif spec.path is not None:
            raise ValueError(f"{where} ({spec.name}): 'path' is only for kind: policy")
        specs.append(spec)
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise ValueError(f"{path}: controller names must be unique, got {names}")
    from ..media.video import slugify   # media loads OpenCV (cv2): a config names its files with it

    files: dict[str, str] = {}
    for n in names:  # logs and videos are named after them: two names may not make one file name
        slug = slugify(n).lower()
        if slug in files:
            raise ValueError(f"{path}: controller names {files[slug]!r} and {n!r} give the same file name "
                             f"({slug}); rename one")
        files[slug] = n
    kwargs: dict[str, Any] = {"controllers": tuple(specs), "policy_root": str(root)}
    if "trajectory" in data:
        kwargs["trajectory"] = _trajectory_from(data["trajectory"], f"{path}: trajectory")
    if data.get("terrain") is not None:
        kwargs["terrain"] = parse_dataclass(StepTerrain, data["terrain"], f"{path}: terrain")
    if any(s.kind == "jump" for s in specs) and "terrain" not in kwargs:
        raise ValueError(f"{path}: a 'jump' controller needs a terrain (terrain: {{height: 0.04, edge_x: 1.0}})")
    if "physics_dt" in data:
        kwargs["physics_dt"] = check_value(data["physics_dt"], float, f"{path}: physics_dt")
    if "engine" in data:
        kwargs["engine"] = check_value(data["engine"], str, f"{path}: engine", {"choices": ENGINES})
    if kwargs.get("engine", "pybullet") != "pybullet" and "terrain" in kwargs:
        raise ValueError(f"{path}: the step task (terrain) runs in PyBullet only, not engine {kwargs['engine']!r}")
    for key, cls in (("video", VideoSpec), ("heatmaps", HeatmapSpec), ("robustness", RobustnessSpec)):
        if key in data:
            kwargs[key] = parse_dataclass(cls, data[key] or {}, f"{path}: {key}")
    hm = kwargs.get("heatmaps", HeatmapSpec())
    unknown_maps = [n for n in hm.controllers if n not in names]
    if unknown_maps:
        raise ValueError(f"{path}: heatmaps.controllers names {unknown_maps}, not in the line-up {names}")
    rob = kwargs.get("robustness", RobustnessSpec())
    kwargs["robustness"] = RobustnessSpec(rob.seeds, _check_scenarios(rob.scenarios, f"{path}: robustness.scenarios"),
                                          rob.push_impulse, rob.push_time)
    if kwargs["robustness"].seeds < 1:
        raise ValueError(f"{path}: robustness.seeds must be at least 1, got {kwargs['robustness'].seeds}")
    v = kwargs.get("video", VideoSpec())
    if v.fps <= 0 or v.width < 16 or v.height < 16 or v.workers < 1:
        raise ValueError(f"{path}: video needs fps > 0, width and height >= 16 and workers >= 1, got {v}")
    for side in ("width", "height"):
        if getattr(v, side) > MAX_VIDEO_SIDE:
            raise ValueError(f"{path}: video.{side} {getattr(v, side)} is over the limit of {MAX_VIDEO_SIDE} pixels")
    return EvalConfig(**kwargs)


def _controller_class(kind: str):
    # The controllers load the MPC's solvers (seconds): only building or checking one needs them.
    from ..controllers import LQRController, MPCController, load_policy
    from ..controllers.jump import JumpController

    return {"mpc": MPCController, "lqr": LQRController, "policy": load_policy, "jump": JumpController}[kind]


def _check_options(spec: ControllerSpec, where: str) -> None:
    """Options must be keyword arguments of the controller's constructor (not the trajectory)."""
    if not spec.options:
        return
    sig = inspect.signature(_controller_class(spec.kind))
    allowed = {p for p in sig.parameters if p not in ("self", "trajectory", "path", "params")}
    unknown = set(spec.options) - allowed
    if unknown:
        raise ValueError(f"{where} ({spec.name}): unknown option(s) {sorted(unknown)} for kind {spec.kind}; "
                         f"allowed: {sorted(allowed)}")


def _trained_on_the_step(path) -> bool:
    """Whether the policy folder ``path`` was trained on EWIP-Jump-v0 (so it observes the step too)."""
    try:
        return json.loads((Path(path) / "policy.json").read_text()).get("env_id") == JUMP_ENV_ID
    except (OSError, ValueError, AttributeError):
        return False   # load_policy names what is wrong with the folder


def build_controllers(config: EvalConfig, trajectory: Trajectory | None = None) -> list:
    """Instantiate the listed controllers for ``trajectory`` (default: the config's)."""
    trajectory = trajectory or config.trajectory
    out = []
    for spec in config.controllers:
        make = _controller_class(spec.kind)
        if spec.kind == "policy":
            if not Path(spec.path).exists():
                raise FileNotFoundError(f"policy of {spec.name!r} not found: {spec.path} "
                                        f"(relative paths resolve against {config.policy_root})")
            options = dict(spec.options)
            if config.terrain is not None and _trained_on_the_step(spec.path):
                options.setdefault("terrain", config.terrain)   # the step this config puts across the path
            try:
                c = make(spec.path, trajectory=trajectory, **options)
            except (OSError, ValueError, KeyError) as err:
                raise ValueError(f"policy of {spec.name!r} at {spec.path} is unreadable: {err}") from err
        else:
            options = dict(spec.options)
            if spec.kind == "jump":
                options.setdefault("edge_x", config.terrain.edge_x)
            try:
                c = make(trajectory, **options)
            except (TypeError, ValueError) as err:
                raise ValueError(f"controller {spec.name!r}: bad options {spec.options}: {err}") from err
        c.name = spec.name
        out.append(c)
    return out
