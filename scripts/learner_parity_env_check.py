"""Do the two learners' training envs differ? One stochastic policy in both, episode outcomes compared.

The learner-parity study (docs/training.md) found the jitted agents' RMS x error beyond SB3's and pointed at
what the two learners share: the JAX env (float32, its banks, its autoreset) against ``EWIPVectorEnv`` (numpy,
float64). This runs one policy folder's actor, plus Gaussian action noise (the off-policy learners'
exploration), in the JAX env in float32, in float64, and in ``EWIPVectorEnv``, each with N robots for T control
steps from the env's own start draws, and tabulates each env's episodes: the mean return with its 95 % CI,
the mean length, and the share that ended by a fall, a slip (the analytic model's ``model_invalid``), leaving
the track, or the time limit.

    python scripts/learner_parity_env_check.py RUN_OR_POLICY [--noise 0.1] [--robots 256] [--steps 800]
        [--out docs/data/studies/learner_parity_env_check.csv]

Each env runs in its own process (float64 JAX needs ``jax_enable_x64`` before JAX starts).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np

ENVS = ("jax_float32", "jax_float64", "numpy_float64")
FIELDS = ("env", "policy", "noise", "robots", "steps", "episodes", "return_mean", "return_ci95", "length_mean",
          "fell", "slipped", "out_of_bounds", "timed_out")


def _actor(folder: Path):
    """The policy folder's actor as a numpy function of raw observations (its normalisation applied)."""
    from safetensors.numpy import load_file

    meta = json.loads((folder / "policy.json").read_text())
    weights = load_file(str(folder / meta["actor"]["weights"]))
    n = len([k for k in weights if k.endswith(".weight")])
    layers = [(weights[f"{2 * i}.weight"].T.astype(np.float64), weights[f"{2 * i}.bias"].astype(np.float64))
              for i in range(n)]
    norm = meta.get("normalization")
    hidden = {"relu": lambda x: np.maximum(x, 0.0), "tanh": np.tanh}[meta["actor"]["activation"]]
    out = {"tanh": np.tanh, "clip": lambda x: np.clip(x, -1.0, 1.0)}[meta["actor"]["output"]]

    def act(obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float32).astype(np.float64)   # what a policy is fed
        if norm is not None:
            x = np.clip((x - np.array(norm["obs_mean"])) / np.sqrt(np.array(norm["obs_var"]) + norm["epsilon"]),
                        -norm["clip_obs"], norm["clip_obs"])
        for i, (w, b) in enumerate(layers):
            x = x @ w + b
            if i < len(layers) - 1:
                x = hidden(x)
        return out(x)

    return act, meta


def _one(env_name: str, folder: Path, noise: float, robots: int, steps: int) -> dict:
    import jax

    if env_name == "jax_float64":
        jax.config.update("jax_enable_x64", True)
    from ewip_bullet.envs import ENV_IDS
    from ewip_bullet.training.env_factory import with_trajectory

    act, meta = _actor(folder)
    kwargs = with_trajectory({**ENV_IDS[meta["env_id"]], **meta["env_kwargs"]})
    rng = np.random.default_rng(0)
    if env_name.startswith("jax"):
        import jax.numpy as jnp

        from ewip_bullet.envs.jax_env import JaxEWIPEnv

        env = JaxEWIPEnv(robots, **kwargs)
        state, obs = env.reset(jax.random.key(0))
        step = jax.jit(env.step)

        def advance(a):
            nonlocal state
            state, o, r, te, tr, info = step(state, jnp.asarray(a))
            return (np.asarray(o), np.asarray(r, float), np.asarray(te), np.asarray(tr),
                    {k: np.asarray(info[k]) for k in ("model_invalid", "state")})
    else:
        from ewip_bullet.envs.vector import EWIPVectorEnv

        env = EWIPVectorEnv(robots, autoreset_mode="same_step", **kwargs)
        obs, _ = env.reset(seed=0)

        def advance(a):
            return env.step(a)
    max_abs_x, fall = env.max_abs_x, env.max_abs_theta
    ret, length = np.zeros(robots), np.zeros(robots)
    ends = {"fell": 0, "slipped": 0, "out_of_bounds": 0, "timed_out": 0}
    returns, lengths = [], []
    obs = np.asarray(obs)
    for _ in range(steps):
        a = np.clip(act(obs) + noise * rng.standard_normal((robots, 2)), -1.0, 1.0)
        obs, r, te, tr, info = advance(a)
        ret += r
        length += 1
        for i in np.flatnonzero(te | tr):
            s = np.asarray(info["state"])[i]
            why = ("timed_out" if tr[i] else "slipped" if info["model_invalid"][i] else
                   "fell" if abs(s[2]) > fall else "out_of_bounds" if abs(s[0]) > max_abs_x else "fell")
            ends[why] += 1
            returns.append(ret[i])
            lengths.append(length[i])
        ret[te | tr] = 0.0
        length[te | tr] = 0.0
    n = len(returns)
    r = np.array(returns)
    return {"env": env_name, "policy": str(folder), "noise": noise, "robots": robots, "steps": steps, "episodes": n,
            "return_mean": float(r.mean()), "return_ci95": float(1.96 * r.std(ddof=1) / math.sqrt(n)),
            "length_mean": float(np.mean(lengths)), **{k: v / n for k, v in ends.items()}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy", type=Path, help="a policy folder, or a run folder (its final_model/)")
    ap.add_argument("--noise", type=float, default=0.1)
    ap.add_argument("--robots", type=int, default=256)
    ap.add_argument("--steps", type=int, default=800)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--one", choices=ENVS, help=argparse.SUPPRESS)   # the per-env child process
    args = ap.parse_args(argv)
    folder = args.policy if (args.policy / "policy.json").exists() else args.policy / "final_model"
    if not (folder / "policy.json").exists():
        ap.error(f"{args.policy}: neither a policy folder nor a run folder with final_model/policy.json")
    if args.one:
        print(json.dumps(_one(args.one, folder, args.noise, args.robots, args.steps)))
        return 0
    rows = []
    for env_name in ENVS:
        out = subprocess.run([sys.executable, __file__, str(folder), "--noise", str(args.noise), "--robots",
                              str(args.robots), "--steps", str(args.steps), "--one", env_name],
                             check=True, capture_output=True, text=True).stdout
        rows.append(json.loads(out.strip().splitlines()[-1]))
        r = rows[-1]
        print(f"{env_name:14s} episodes {r['episodes']:5d}  return {r['return_mean']:8.2f} ± {r['return_ci95']:.2f}  "
              f"length {r['length_mean']:6.1f}  fell {r['fell']:.3f} slipped {r['slipped']:.3f} "
              f"out {r['out_of_bounds']:.3f} timed out {r['timed_out']:.3f}", flush=True)
    if args.out:
        new = not args.out.exists()
        with open(args.out, "a", newline="") as f:
            w = csv.DictWriter(f, FIELDS)
            if new:
                w.writeheader()
            w.writerows(rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
