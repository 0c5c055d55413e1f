"""Trained RL policies (SB3 DDPG/PPO) as controllers with the common interface.

A shipped policy is a data-only folder (``policies/<variant>/``, format version 1):

* ``policy.json`` — how it was made (algorithm, env id and kwargs, control period,
  error-history length, config, seed, env steps, episodes, wall-clock time, commit),
  ``"actor"``: the network (layer sizes, activation, output squashing, weights file) and
  ``"normalization"``: the observation statistics (mean, var, clip_obs, epsilon) or null;
* ``actor.safetensors`` — the actor's weights;
* ``policy.onnx`` — the same actor with the normalisation folded in (input: the raw
  float32 observation ``obs``; output: the action ``action`` in [-1, 1]).

:func:`load_policy` turns such a folder into a :class:`PolicyController` without
unpickling anything: the actor is rebuilt as a ``torch.nn.Sequential`` from the metadata
and its weights are read from the safetensors file (``backend="torch"``, the default), or
``policy.onnx`` is run with onnxruntime (``backend="onnx"``, what a robot would run).

Stable-Baselines3 files (``model.zip``, ``vecnormalize.pkl``) are pickles: loading one can
run any code its author put in it. They are loaded only on request —
``trust_pickle=True`` or the environment variable ``EWIP_TRUST_PICKLE=1`` — and
``ewip train export`` converts them into the data-only format.

The controller builds the observation the policy was trained on with
:class:`ewip_bullet.task.Observation` (the 10-state, then ``error_history`` error pairs)
and returns the deterministic action scaled to physical units ``(tau, f_in)``.
"""

from __future__ import annotations

import json
import os
import pickle
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from .. import schema
from ..envs.jump import StepTerrain, step_observation
from ..envs import EWIP2_ENV_IDS
from ..robots.ewip.params import EWIPParams
from ..robots.ewip2.learning import ACTION_DIM as VELOCITY_ACTION_DIM, VelocityPolicy
from ..robots.ewip2.params import EWIP2Params
from ..robots.ewip2.task import VelocityObservation
from ..task import STATE_DIM, ActionFilter, Observation
from ..trajectory import PAPER_TRAJECTORY, Trajectory
from .base import Controller
from .policy_folder import (FORMAT_VERSION, META_FILE, ONNX_FILE, SETTINGS_KEYS, WEIGHTS_FILE, ActorSpec,
                            Normalization, build_actor, check_folder, file_sha256, save_policy, settings_sha256)

__all__ = ["PolicyController", "policy_controller", "is_velocity_policy", "load_policy", "save_policy", "build_actor", "Normalization", "ActorSpec",
           "PickleRefusedError", "FORMAT_VERSION", "BACKENDS", "TRUST_PICKLE_ENV", "trusted", "pickle_refused",
           "rehash_policy"]

#: What :func:`load_policy` can run the actor with.
BACKENDS = ("torch", "onnx")
#: Set to ``1`` to allow unpickling (same as ``trust_pickle=True``).
TRUST_PICKLE_ENV = "EWIP_TRUST_PICKLE"


class PickleRefusedError(ValueError):
    """Loading a pickle-based file was refused because it was not trusted."""


def trusted(trust_pickle: bool) -> bool:
    """Whether unpickling is allowed: ``trust_pickle`` (``--trust-pickle``) or ``EWIP_TRUST_PICKLE=1``."""
    return bool(trust_pickle) or os.environ.get(TRUST_PICKLE_ENV, "") == "1"


def pickle_refused(path: Path, why: str = "") -> PickleRefusedError:
    """The one refusal of every path that would unpickle ``path`` (a Stable-Baselines3 ``model.zip``, whose
    ``data`` entry holds cloudpickled objects, or a ``.pkl``) without the opt-in; ``why``: what needs it."""
    return PickleRefusedError(
        f"{path}: refusing to load a pickle-based file (Stable-Baselines3 model.zip / .pkl){why}: unpickling can "
        f"run arbitrary code from the file. Use a data-only policy folder ({META_FILE} + {WEIGHTS_FILE}) instead, "
        f"or, if you trust where it came from, opt in with --trust-pickle (ewip train, ewip train export), "
        f"load_policy(..., trust_pickle=True) or {TRUST_PICKLE_ENV}=1.")


class Policy(Protocol):
    """Raw float32 observations ``(n, dim)`` to actions ``(n, 2)`` in [-1, 1]."""

    def __call__(self, obs: np.ndarray) -> np.ndarray: ...


class TorchPolicy:
    """The data-only actor run with torch (normalisation applied in numpy first)."""

    def __init__(self, net, normalization: Normalization | None) -> None:
        self.net = net.eval()
        self.normalization = normalization

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        """SB3's ``model.predict`` on an already normalised observation (the actor is deterministic)."""
        import torch  # ~1 s to import: only the torch backend needs it

        x = np.asarray(obs, dtype=np.float32)
        with torch.inference_mode():
            a = self.net(torch.from_numpy(x.reshape(-1, x.shape[-1]))).numpy()
        return a.reshape(x.shape[:-1] + a.shape[-1:]), None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        norm = obs if self.normalization is None else self.normalization(obs)
        return self.predict(norm)[0]


class OnnxPolicy:
    """``policy.onnx`` run with onnxruntime (normalisation inside the graph)."""

    def __init__(self, path: Path, dim: int) -> None:
        import onnxruntime as ort  # only the onnx backend needs it

        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1  # a 2-layer MLP: threads cost more than they gain
        try:
            self.session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        except Exception as err:  # onnxruntime raises its own exception types
            raise ValueError(f"{path}: not a loadable ONNX model: {err}") from None
        inputs, outputs = self.session.get_inputs(), self.session.get_outputs()
        if [i.name for i in inputs] != ["obs"] or [o.name for o in outputs] != ["action"]:
            raise ValueError(f"{path}: expected one input 'obs' and one output 'action'")
        got = inputs[0].shape[-1]
        if got != dim:
            raise ValueError(f"{path}: observation-size mismatch: the model observes {got} values, "
                             f"{META_FILE} implies {dim}")

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float32)
        a = self.session.run(["action"], {"obs": x.reshape(-1, x.shape[-1])})[0]
        return a.reshape(x.shape[:-1] + a.shape[-1:])


class SB3Policy:
    """A trusted Stable-Baselines3 model (``trust_pickle``): ``model.predict`` after the normalisation."""

    def __init__(self, model: Any, normalization: Normalization | None) -> None:
        self.model = model
        self.normalization = normalization

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, Any]:
        return self.model.predict(obs, deterministic=deterministic)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        norm = obs if self.normalization is None else self.normalization(obs)
        action, _ = self.model.predict(norm, deterministic=True)
        return np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)


# ----------------------------------------------------------------------------- the controller

class PolicyController(Controller):
    """A trained policy behind ``reset()`` / ``act(state, t)``.

    ``act`` must be called once per control step (every ``control_dt``), as
    :func:`ewip_bullet.runner.run_episode` does: each call ages the error history.
    """

    def __init__(self, policy: Policy, meta: dict[str, Any], normalization: Normalization | None = None,
                 trajectory: Trajectory = PAPER_TRAJECTORY, params: EWIPParams = EWIPParams(),
                 name: str | None = None, backend: str = "torch", terrain=None) -> None:
        super().__init__(trajectory=trajectory, params=params, control_dt=float(meta["control_dt"]))
        self.policy = policy
        self.model = policy  # SB3-style ``predict`` on normalised observations (torch / SB3 backends)
        self.meta = meta
        self.backend = backend
        self.name = name or meta.get("variant", "policy")
        self.error_history = int(meta.get("error_history", 0))
        self.normalization = normalization
        self._obs = _observation_builder(meta)
        self._fresh = True
        # The training env's action filter (env_kwargs' action_filter), applied here as the env applied it.
        self.action_filter = ActionFilter.from_options({**_env_kwargs(meta), "control_dt": meta["control_dt"]})
        self._applied = np.zeros(2)
        self._scale = np.array([params.tau_max, params.f_in_max])
        self.terrain = None
        if meta.get("env_id") == JUMP_ID:   # EWIP-Jump-v0's policies also see the step
            self.terrain = terrain if terrain is not None else StepTerrain.of((meta.get("env_kwargs") or {}).get("terrain"))
        elif terrain is not None:
            raise ValueError(f"terrain= is for policies trained on {JUMP_ID}; this one was trained on "
                             f"{meta.get('env_id')!r}")

    def reset(self) -> None:
        self._fresh = True
        self._applied = np.zeros(2)

    def observation(self, state: np.ndarray, t: float) -> np.ndarray:
        """The policy's observation at ``(state, t)`` (ages the error history; float32, unnormalised)."""
        state = np.asarray(state, dtype=float)
        if state.shape != (STATE_DIM,):
            raise ValueError(f"state must have shape ({STATE_DIM},), got {state.shape}")
        ref = np.array([float(self.trajectory.x_ref(t)), float(self.trajectory.z_ref(t))])
        ahead = self._obs.ahead_from_trajectory(self.trajectory, t, self.control_dt)
        obs = self._obs.reset(state, ref, ahead=ahead) if self._fresh else self._obs.step(state, ref, ahead=ahead)
        self._fresh = False
        if self.terrain is not None:
            return np.concatenate([obs, step_observation(state, self.terrain, self.params.wheel_radius)]).astype(
                np.float32)
        return obs.astype(np.float32)  # a copy: the builder reuses its buffer

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """Apply the training run's VecNormalize statistics (identity when it had none)."""
        return obs if self.normalization is None else self.normalization(obs)

    def action(self, obs: np.ndarray) -> tuple[float, float]:
        """``(tau, f_in)`` for a raw observation (as :meth:`observation` returns it)."""
        a = np.clip(np.asarray(self.policy(obs), dtype=float).ravel(), -1.0, 1.0)
        if self.action_filter is not None:   # one call per control step, as the env filters its steps
            a = self._applied = self.action_filter(a, self._applied)
        a = a * self._scale
        return float(a[0]), float(a[1])

    def act(self, state: np.ndarray, t: float) -> tuple[float, float]:
        return self.action(self.observation(state, t))


# ----------------------------------------------------------------------------- loading

#: The terrain task's id (its policies observe the step too; see :mod:`ewip_bullet.envs.jump`).
JUMP_ID = "EWIP-Jump-v0"
_JUMP_EXTRA = 3


def _observation_dim(meta: dict[str, Any]) -> int:
    if is_velocity_policy(meta):
        return VelocityObservation(int(meta.get("error_history", 0))).dim
    return _observation_builder(meta).dim + (_JUMP_EXTRA if meta.get("env_id") == JUMP_ID else 0)


def _action_dim(meta: dict[str, Any]) -> int:
    return VELOCITY_ACTION_DIM if is_velocity_policy(meta) else 2


def is_velocity_policy(meta: dict[str, Any]) -> bool:
    """Whether ``policy.json`` is a two-wheeled velocity-task policy's (``EWIP2-Velocity-v0`` / ``-EH-v0``)."""
    return meta.get("env_id") in EWIP2_ENV_IDS


def policy_controller(policy: Policy, meta: dict[str, Any], normalization: Normalization | None = None,
                      trajectory: Trajectory = PAPER_TRAJECTORY, params=None, backend: str = "torch",
                      terrain=None):
    """The controller of a trained ``policy`` for the robot its ``meta`` (``policy.json``) names: a
    :class:`PolicyController` for the planar robot's envs, a
    :class:`~ewip_bullet.robots.ewip2.learning.VelocityPolicy` for the two-wheeled velocity task
    (``params`` then an ``EWIP2Params``; ``trajectory`` and ``terrain`` are the planar robot's)."""
    robot = EWIP2Params if is_velocity_policy(meta) else EWIPParams
    if params is not None and not isinstance(params, robot):
        raise ValueError(f"this policy was trained on {meta.get('env_id')!r}, whose robot takes {robot.__name__}; "
                         f"params is a {type(params).__name__}")
    if is_velocity_policy(meta):
        if terrain is not None:
            raise ValueError(f"terrain= is for policies trained on {JUMP_ID}; this one was trained on "
                             f"{meta.get('env_id')!r}")
        return VelocityPolicy(policy, meta, normalization, params=EWIP2Params() if params is None else params,
                              backend=backend)
    return PolicyController(policy, meta, normalization, trajectory=trajectory,
                            params=EWIPParams() if params is None else params, backend=backend, terrain=terrain)


def _observation_builder(meta: dict[str, Any]) -> Observation:
    """The training env's observation, rebuilt from ``policy.json``: ``error_history`` and the
    observation options of its ``env_kwargs`` (``relative_observation``, ``reference_preview``,
    ``integral_error``, which integrates over the policy's ``control_dt``)."""
    options = {**_env_kwargs(meta), "control_dt": meta["control_dt"]}
    return Observation.from_options(int(meta.get("error_history", 0)), options)


def _env_kwargs(meta: dict[str, Any]) -> dict[str, Any]:
    env_kwargs = meta.get("env_kwargs") or {}
    return env_kwargs if isinstance(env_kwargs, dict) else {}


def _read_meta(meta_path: Path) -> dict[str, Any]:
    if not meta_path.is_file():
        raise FileNotFoundError(f"{meta_path}: no such file (a policy folder holds {META_FILE})")
    try:
        meta = json.loads(meta_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{meta_path}: not valid JSON: {err}") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{meta_path}: expected a JSON object, got {type(meta).__name__}")
    for key in ("algo", "control_dt"):
        if key not in meta:
            raise ValueError(f"{meta_path}: missing {key!r}")
    eh = meta.get("error_history", 0)
    schema.number(eh, f"{meta_path}: error_history", integer=True, lo=0)
    return meta


def load_policy(path: str | Path, trajectory: Trajectory = PAPER_TRAJECTORY, params=None,
                backend: str = "torch", trust_pickle: bool = False, terrain=None,
                allow_unhashed: bool = False):
    """Load a policy folder as a controller: a :class:`PolicyController` for the planar robot's envs, a
    :class:`~ewip_bullet.robots.ewip2.learning.VelocityPolicy` for the two-wheeled velocity task
    (:func:`policy_controller`).

    Args:
        path: the folder, or a file in it (``policy.json``; ``model.zip`` / ``.pkl`` only when trusted).
        trajectory: the reference to track (the paper's, which the policies were trained on, by default).
        params: the robot (scales the normalised action to N·m and N; default: the nominal one of the robot
            the policy was trained on).
        backend: ``"torch"`` (``actor.safetensors``) or ``"onnx"`` (``policy.onnx`` with onnxruntime).
        terrain: for a policy trained on EWIP-Jump-v0, the step it meets (a ``StepTerrain``; default: its
            training env's), whose distance, height and clearance it observes.
        trust_pickle: allow loading a Stable-Baselines3 ``model.zip`` + ``vecnormalize.pkl`` (pickles: they
            can run code) when the folder has no data-only actor, or when ``path`` names such a file.
            ``EWIP_TRUST_PICKLE=1`` does the same.
        allow_unhashed: load a folder whose ``policy.json`` records no SHA-256 of its files (``'files'``), which
            is otherwise refused; ``ewip policy rehash`` records them once the folder is known to be good.
    Raises:
        FileNotFoundError: a file the format needs is missing.
        PickleRefusedError: only pickle-based files are there (or named) and they are not trusted.
        ValueError: an unknown backend, a corrupt or inconsistent file (the message names it).
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose one of {BACKENDS}")
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such policy folder or file")
    folder = path.parent if path.is_file() else path
    named_pickle = path.is_file() and path.suffix in (".zip", ".pkl")
    if named_pickle or (not (folder / WEIGHTS_FILE).exists() and (folder / "model.zip").exists()):
        if not trusted(trust_pickle):
            raise pickle_refused(path if named_pickle else folder / "model.zip")
        if backend != "torch":
            raise ValueError(f"{folder}: backend {backend!r} needs a data-only folder ({ONNX_FILE}); "
                             f"convert it with 'ewip train export'")
        return _load_sb3(folder, trajectory, params)

    meta_path = folder / META_FILE
    meta = _read_meta(meta_path)
    if "actor" not in meta or "format_version" not in meta:
        raise ValueError(f"{meta_path}: not a data-only policy (no 'format_version' / 'actor'); convert the folder "
                         f"with 'ewip train export'")
    if meta["format_version"] != FORMAT_VERSION:
        raise ValueError(f"{meta_path}: format_version {meta['format_version']!r} is not supported "
                         f"(this version reads {FORMAT_VERSION})")
    dim = _observation_dim(meta)
    try:
        spec = ActorSpec.from_dict(meta["actor"])
        norm = Normalization.from_dict(meta.get("normalization"), dim)
    except ValueError as err:
        raise ValueError(f"{meta_path}: {err}") from None
    if spec.layers[0] != dim:
        raise ValueError(f"{meta_path}: observation-size mismatch: the actor observes {spec.layers[0]} values, "
                         f"error_history {meta.get('error_history', 0)} implies {dim}")
    if spec.layers[-1] != _action_dim(meta):
        raise ValueError(f"{meta_path}: the actor outputs {spec.layers[-1]} values, the robot takes "
                         f"{_action_dim(meta)}")
    if "observation_dim" in meta and meta["observation_dim"] != spec.layers[0]:
        raise ValueError(f"{meta_path}: observation_dim {meta['observation_dim']!r} disagrees with the actor's "
                         f"{spec.layers[0]} inputs")
    check_folder(folder, meta, meta_path, allow_unhashed)

    onnx_path = folder / ONNX_FILE
    if backend == "onnx" and not onnx_path.is_file():
        raise FileNotFoundError(f"{onnx_path}: no such file (backend='onnx' runs it)")
    torch_policy = TorchPolicy(_load_weights(folder / WEIGHTS_FILE, spec), norm)
    if onnx_path.is_file():
        onnx_policy = OnnxPolicy(onnx_path, dim)
        _check_backends_agree(torch_policy, onnx_policy, norm, dim, folder)
    policy: Policy = onnx_policy if backend == "onnx" else torch_policy
    return policy_controller(policy, meta, norm, trajectory=trajectory, params=params, backend=backend,
                             terrain=terrain)


#: Largest difference of the two backends' actions (in [-1, 1]) on the same observation: float32 rounding.
BACKEND_TOLERANCE = 1e-4


def _check_backends_agree(torch_policy: "TorchPolicy", onnx_policy: "OnnxPolicy", norm: "Normalization | None",
                          dim: int, folder: Path) -> None:
    """Torch and ONNX act alike on a few observations (at the normalisation's mean and a spread about it),
    so a folder mixing one policy's weights with another's graph is refused however it was assembled."""
    rng = np.random.default_rng(0)
    centre, scale = (np.zeros(dim), np.ones(dim)) if norm is None else (norm.mean, np.sqrt(norm.var + norm.epsilon))
    obs = (centre + scale * np.vstack([np.zeros(dim), rng.normal(size=(7, dim))])).astype(np.float32)
    gap = float(np.max(np.abs(torch_policy(obs) - onnx_policy(obs))))
    if not gap <= BACKEND_TOLERANCE:
        raise ValueError(f"{folder}: {WEIGHTS_FILE} and {ONNX_FILE} disagree (actions differ by up to {gap:.3g} on "
                         "the same observations): the two files are not the same policy")


def rehash_policy(path: str | Path) -> list[str]:
    """Record the SHA-256 of a policy folder's files and settings in its ``policy.json``, for a folder that
    records none (written before they were recorded, or edited by hand). Every other check of
    :func:`load_policy` runs first, the two backends' agreement included, and hashes it records already must
    match (a mismatch means a file changed since: rehashing would hide it). Returns
    the lines that say what is now trusted."""
    folder = Path(path)
    folder = folder.parent if folder.is_file() else folder
    meta_path = folder / META_FILE
    meta = _read_meta(meta_path)
    # Every check but the missing hashes; hashes it does record must still match (a changed file is named).
    load_policy(folder, allow_unhashed=True)
    names = [n for n in (WEIGHTS_FILE, ONNX_FILE) if (folder / n).is_file()]
    if isinstance(meta.get("files"), dict) and all(n in meta["files"] for n in names) and meta.get("settings_sha256"):
        raise ValueError(f"{meta_path}: already records its hashes, and its files match them: nothing to rehash")
    meta["files"] = {n: file_sha256(folder / n) for n in names}
    meta["settings_sha256"] = settings_sha256(meta)
    tmp = folder / (META_FILE + ".tmp")
    tmp.write_text(json.dumps(meta, indent=2) + "\n")
    tmp.replace(meta_path)
    lines = [f"{n}: sha256 {meta['files'][n]}" for n in names]
    lines.append(f"{META_FILE}: its settings ({', '.join(SETTINGS_KEYS[:-1])}) as they are now")
    if ONNX_FILE in names:
        lines.append(f"checked: {WEIGHTS_FILE} and {ONNX_FILE} act alike (within {BACKEND_TOLERANCE:g}) on 8 "
                     "observations")
    return lines


def _load_weights(weights_path: Path, spec: ActorSpec):
    # safetensors.torch imports torch (~1 s): only the torch backend reads the weights.
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    if not weights_path.is_file():
        raise FileNotFoundError(f"{weights_path}: no such file (the actor's weights)")
    try:
        tensors = load_file(str(weights_path), device="cpu")
    except (SafetensorError, OSError, ValueError) as err:
        raise ValueError(f"{weights_path}: not a readable safetensors file: {err}") from None
    bad = [k for k, v in tensors.items() if not bool(v.isfinite().all())]
    if bad:
        raise ValueError(f"{weights_path}: non-finite weights in {bad}")
    net = build_actor(spec)
    try:
        net.load_state_dict(tensors, strict=True)
    except RuntimeError as err:  # missing/unexpected keys or wrong shapes (e.g. another observation size)
        raise ValueError(f"{weights_path}: does not match the actor in {META_FILE}: {err}") from None
    return net


def _load_sb3(folder: Path, trajectory: Trajectory, params):
    """The pre-format-1 folder: SB3 ``model.zip`` (+ ``vecnormalize.pkl``). Trusted callers only."""
    import stable_baselines3  # several seconds to import, for the trusted pickle path only

    meta = _read_meta(folder / META_FILE)
    algo = str(meta["algo"]).upper()
    cls = getattr(stable_baselines3, algo, None)
    if cls is None:
        raise ValueError(f"{folder / META_FILE}: unknown algorithm {meta['algo']!r}")
    zip_path = folder / "model.zip"
    if not zip_path.is_file():
        raise FileNotFoundError(f"{zip_path}: no such file")
    model = cls.load(zip_path, device="cpu", print_system_info=False)
    dim = _observation_dim(meta)
    got = int(np.prod(model.observation_space.shape))
    if got != dim:
        raise ValueError(f"{zip_path}: observation-size mismatch: the model observes {got} values, "
                         f"{META_FILE} implies {dim}")
    norm = None
    vn = folder / "vecnormalize.pkl"
    if vn.exists():
        with open(vn, "rb") as f:
            stats = pickle.load(f)
        if getattr(stats, "norm_obs", True):
            norm = Normalization(np.asarray(stats.obs_rms.mean, dtype=np.float64),
                                 np.asarray(stats.obs_rms.var, dtype=np.float64),
                                 float(stats.clip_obs), float(stats.epsilon))
    return policy_controller(SB3Policy(model, norm), meta, norm, trajectory=trajectory, params=params,
                             backend="sb3")
