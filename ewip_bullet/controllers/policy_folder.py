"""The data-only policy folder (format version 1): what it holds and how it is written.

:class:`ActorSpec` (the network's layers, activation and output) and :class:`Normalization` (the
observation statistics) are what ``policy.json`` records; :func:`build_actor` makes the torch network
whose state dict ``actor.safetensors`` holds. :func:`check_folder` verifies that a folder's files and
settings are the ones it was saved with (their SHA-256), and :func:`save_policy` writes a folder, the ONNX
graph (``policy.onnx``, normalisation folded in) included. Loading one is
:func:`ewip_bullet.controllers.policy.load_policy`.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..limits import MAX_LAYER_UNITS

#: Version of the data-only folder layout written by :func:`save_policy`.
FORMAT_VERSION = 1
WEIGHTS_FILE, ONNX_FILE, META_FILE = "actor.safetensors", "policy.onnx", "policy.json"
ACTIVATIONS = ("relu", "tanh")
#: ``tanh``: a tanh output layer (DDPG's actor); ``clip``: the Gaussian mean clipped to [-1, 1]
#: (PPO's deterministic action, as SB3 clips it to the action space).
OUTPUTS = ("tanh", "clip")


# ----------------------------------------------------------------------------- the network

@dataclass(frozen=True)
class ActorSpec:
    """The actor's architecture: ``layers`` are the sizes from the observation to the action."""

    layers: tuple[int, ...]
    activation: str
    output: str

    def __post_init__(self) -> None:
        if len(self.layers) < 2 or not all(isinstance(n, int) and n > 0 for n in self.layers):
            raise ValueError(f"actor layers must be >= 2 positive integers, got {self.layers!r}")
        if max(self.layers) > MAX_LAYER_UNITS:   # before any weight is read or allocated
            raise ValueError(f"actor layers: a layer of {max(self.layers)} units is over the limit of {MAX_LAYER_UNITS}")
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"actor activation must be one of {ACTIVATIONS}, got {self.activation!r}")
        if self.output not in OUTPUTS:
            raise ValueError(f"actor output must be one of {OUTPUTS}, got {self.output!r}")

    @classmethod
    def from_dict(cls, data: Any) -> "ActorSpec":
        if not isinstance(data, dict):
            raise ValueError(f"'actor' must be a mapping, got {type(data).__name__}")
        try:
            return cls(tuple(data["layers"]), data["activation"], data["output"])
        except KeyError as err:
            raise ValueError(f"'actor' lacks {err}") from None
        except TypeError as err:
            raise ValueError(f"'actor': {err}") from None

    def to_dict(self) -> dict[str, Any]:
        return {"layers": list(self.layers), "activation": self.activation, "output": self.output,
                "weights": WEIGHTS_FILE}


def build_actor(spec: ActorSpec):
    """The actor as ``torch.nn.Sequential``: Linear, activation, …, Linear, then Tanh (``tanh``)
    or Hardtanh(-1, 1) (``clip``). Its state-dict keys (``0.weight``, ``0.bias``, ``2.weight``…)
    are those of ``actor.safetensors``."""
    from torch import nn  # torch (~1 s to import) only when an actor is built

    act = {"relu": nn.ReLU, "tanh": nn.Tanh}[spec.activation]
    mods: list[nn.Module] = []
    for i, (n_in, n_out) in enumerate(zip(spec.layers[:-1], spec.layers[1:])):
        mods.append(nn.Linear(n_in, n_out))
        if i < len(spec.layers) - 2:
            mods.append(act())
    mods.append(nn.Tanh() if spec.output == "tanh" else nn.Hardtanh(-1.0, 1.0))
    return nn.Sequential(*mods)


@dataclass(frozen=True)
class Normalization:
    """VecNormalize's observation statistics: ``clip((obs − mean) / sqrt(var + epsilon), ±clip_obs)``."""

    mean: np.ndarray
    var: np.ndarray
    clip_obs: float = 10.0
    epsilon: float = 1e-8

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        # float64 arithmetic, as VecNormalize does, then float32 as the policy receives it.
        return np.clip((obs - self.mean) / np.sqrt(self.var + self.epsilon),
                       -self.clip_obs, self.clip_obs).astype(np.float32)

    @classmethod
    def from_dict(cls, data: Any, dim: int) -> "Normalization | None":
        if data is None:
            return None
        if not isinstance(data, dict):
            raise ValueError(f"'normalization' must be a mapping or null, got {type(data).__name__}")
        try:
            mean = np.asarray(data["obs_mean"], dtype=np.float64)
            var = np.asarray(data["obs_var"], dtype=np.float64)
            clip_obs, eps = float(data["clip_obs"]), float(data["epsilon"])
        except KeyError as err:
            raise ValueError(f"'normalization' lacks {err}") from None
        except (TypeError, ValueError) as err:
            raise ValueError(f"'normalization': {err}") from None
        if mean.shape != (dim,) or var.shape != (dim,):
            raise ValueError(f"observation-size mismatch: 'normalization' has {mean.shape} mean and {var.shape} var, "
                             f"the observation has {dim} values")
        if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(var)) and np.all(var >= 0) and clip_obs > 0
                and np.isfinite(clip_obs) and eps >= 0):
            raise ValueError("'normalization' must hold finite means, non-negative variances, clip_obs > 0")
        return cls(mean, var, clip_obs, eps)

    def to_dict(self) -> dict[str, Any]:
        return {"obs_mean": [float(v) for v in self.mean], "obs_var": [float(v) for v in self.var],
                "clip_obs": float(self.clip_obs), "epsilon": float(self.epsilon)}


def file_sha256(path: Path) -> str:
    """SHA-256 of a file's bytes, as hex."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


#: The entries of ``policy.json`` that decide what the policy computes (the observation it is fed, the
#: normalisation and the actor the torch backend applies); ``settings_sha256`` covers them, as ``files``
#: covers the weights and the ONNX graph, so the two backends cannot be made to disagree.
SETTINGS_KEYS = ("algo", "env_id", "env_kwargs", "control_dt", "physics_dt", "error_history", "observation_dim",
                 "normalize", "actor", "normalization", "onnx", "files")


def settings_sha256(meta: dict[str, Any]) -> str:
    """SHA-256 of the :data:`SETTINGS_KEYS` entries of ``meta``, as canonical JSON."""
    settings = {k: meta.get(k) for k in SETTINGS_KEYS}
    return hashlib.sha256(json.dumps(settings, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def check_folder(folder: Path, meta: dict[str, Any], meta_path: Path, allow_unhashed: bool = False) -> None:
    """The folder as a whole: no file that is a link out of it, each file's SHA-256 as ``policy.json`` records
    it and its settings as ``settings_sha256`` records them (as every folder written by :func:`save_policy`
    does), so an actor and an ONNX graph from different policies cannot be mixed. A folder that records no
    hashes is refused unless ``allow_unhashed``."""
    root = folder.resolve()
    for name in (META_FILE, WEIGHTS_FILE, ONNX_FILE):
        f = folder / name
        if f.is_symlink() and root not in f.resolve().parents:
            raise ValueError(f"{f}: a link leading out of the policy folder ({f.resolve()}); refusing it")
    files, digest = meta.get("files"), meta.get("settings_sha256")
    present = [name for name in (WEIGHTS_FILE, ONNX_FILE) if (folder / name).is_file()]
    unhashed = (digest is None or not isinstance(files, dict)
                or any(name not in files for name in present))
    if unhashed and not allow_unhashed:
        raise ValueError(f"{meta_path}: does not record the SHA-256 of each of its files ('files') and of its "
                         "settings ('settings_sha256'), so nothing shows they belong together; if you trust the "
                         f"folder, record them with 'ewip policy rehash {folder}', or load it with "
                         "allow_unhashed=True")
    if files is not None:
        if not isinstance(files, dict) or not all(isinstance(v, str) for v in files.values()):
            raise ValueError(f"{meta_path}: 'files' must map file names to SHA-256 hex digests")
        for name, sha in files.items():
            f = folder / name
            if name not in (WEIGHTS_FILE, ONNX_FILE):
                raise ValueError(f"{meta_path}: 'files' names {name!r}, which is not part of a policy folder")
            if f.is_file() and file_sha256(f) != sha:
                raise ValueError(f"{f}: its SHA-256 differs from the one {META_FILE} records: the file is not the "
                                 "one this policy was saved with (from another policy, or changed since)")
    if digest is not None and digest != settings_sha256(meta):
        raise ValueError(f"{meta_path}: its settings ({', '.join(SETTINGS_KEYS[:-1])}) differ from those it was "
                         "saved with (settings_sha256): edited since, so the torch and ONNX backends would disagree")


# ----------------------------------------------------------------------------- saving

def save_policy(dest: str | Path, spec: ActorSpec, state_dict: dict[str, Any], normalization: Normalization | None,
                meta: dict[str, Any]) -> Path:
    """Write the data-only folder: ``policy.json`` (``meta`` + format, actor, normalisation),
    ``actor.safetensors`` and ``policy.onnx``; returns ``dest``."""
    from safetensors.torch import save_file  # imports torch (~1 s)

    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    net = build_actor(spec)
    net.load_state_dict(state_dict, strict=True)  # checks keys and shapes before anything is written
    tensors = {k: v.detach().to("cpu").contiguous().clone() for k, v in net.state_dict().items()}
    save_file(tensors, str(dest / WEIGHTS_FILE), metadata={"format": "ewip-actor", "format_version": "1"})
    (dest / ONNX_FILE).write_bytes(_onnx_model(spec, tensors, normalization).SerializeToString())
    full = dict(meta)
    full.update(format_version=FORMAT_VERSION, observation_dim=spec.layers[0], normalize=normalization is not None,
                actor=spec.to_dict(), normalization=None if normalization is None else normalization.to_dict(),
                onnx=ONNX_FILE, files={name: file_sha256(dest / name) for name in (WEIGHTS_FILE, ONNX_FILE)})
    full["settings_sha256"] = settings_sha256(full)
    tmp = dest / (META_FILE + ".tmp")
    tmp.write_text(json.dumps(full, indent=2) + "\n")
    tmp.replace(dest / META_FILE)
    return dest


def _onnx_model(spec: ActorSpec, tensors: dict[str, Any], normalization: Normalization | None):
    """The actor as an ONNX graph (opset 17) with the normalisation folded in, written with
    onnx.helper (plain Gemm/Relu/Tanh/Clip nodes: no exporter, any ONNX runtime runs it)."""
    import onnx  # only when saving: loading a policy never builds a graph
    from onnx import TensorProto, helper, numpy_helper

    dim = spec.layers[0]
    nodes, inits = [], []
    x = "obs"
    if normalization is not None:
        # In float64 like VecNormalize, so the graph's normalised input equals the numpy one.
        inits += [numpy_helper.from_array(normalization.mean.astype(np.float64), "obs_mean"),
                  numpy_helper.from_array(np.sqrt(normalization.var + normalization.epsilon), "obs_std"),
                  numpy_helper.from_array(np.array(-normalization.clip_obs), "clip_lo"),
                  numpy_helper.from_array(np.array(normalization.clip_obs), "clip_hi")]
        nodes += [helper.make_node("Cast", ["obs"], ["obs64"], to=TensorProto.DOUBLE),
                  helper.make_node("Sub", ["obs64", "obs_mean"], ["centred"]),
                  helper.make_node("Div", ["centred", "obs_std"], ["scaled"]),
                  helper.make_node("Clip", ["scaled", "clip_lo", "clip_hi"], ["clipped"]),
                  helper.make_node("Cast", ["clipped"], ["obs_norm"], to=TensorProto.FLOAT)]
        x = "obs_norm"
    n_linear = len(spec.layers) - 1
    for i in range(n_linear):
        k = 2 * i  # index of the Linear in build_actor's Sequential
        w, b = f"{k}.weight", f"{k}.bias"
        inits += [numpy_helper.from_array(tensors[w].numpy().astype(np.float32), w),
                  numpy_helper.from_array(tensors[b].numpy().astype(np.float32), b)]
        nodes.append(helper.make_node("Gemm", [x, w, b], [f"linear{i}"], transB=1))
        x = f"linear{i}"
        if i < n_linear - 1:
            nodes.append(helper.make_node({"relu": "Relu", "tanh": "Tanh"}[spec.activation], [x], [f"hidden{i}"]))
            x = f"hidden{i}"
    if spec.output == "tanh":
        nodes.append(helper.make_node("Tanh", [x], ["action"]))
    else:
        inits += [numpy_helper.from_array(np.array(-1.0, np.float32), "one_lo"),
                  numpy_helper.from_array(np.array(1.0, np.float32), "one_hi")]
        nodes.append(helper.make_node("Clip", [x, "one_lo", "one_hi"], ["action"]))
    graph = helper.make_graph(
        nodes, "ewip_actor",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", dim])],
        [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["batch", spec.layers[-1]])],
        initializer=inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)], producer_name="ewip_bullet")
    model.ir_version = 8  # readable by onnxruntime >= 1.10
    onnx.checker.check_model(model)
    return model
