"""Benchmark: env steps per wall-clock minute of the jitted learner (``learner: jax``) against SB3,
side by side in one run on one pinned core, and the JAX env alone.

Usage::

    taskset -c 1 python benchmarks/bench_fast_learner.py            # 60 s per learner
    taskset -c 1 python benchmarks/bench_fast_learner.py --seconds 120 --write

Each learner trains from scratch for ``--seconds`` of wall-clock, **compile time included**, on the
settings of the shipped configs (no evaluations, no checkpoints, no logging: the learner alone):

- SB3 PPO on the numpy vector env: ``ppo_eh_analytic.yaml`` (gSDE as shipped);
- jax PPO: ``ppo_eh_fast.yaml``; SB3 DDPG: ``ddpg_eh_analytic.yaml``; jax DDPG: ``ddpg_eh_fast.yaml``;
- jax TD3 and SAC on ``ddpg_eh_fast.yaml``'s env and sizes (policy delay 2 / target noise 0.2; SAC with
  learning rate 3e-4 and ``log_std_init`` −2);

and reports the env steps reached. "The paper's budget" is the time to 10,000 PPO episodes of 1,000 steps
(10 M env steps at 0.01 s) and 9,000 DDPG episodes of 200 steps (1.8 M env steps at 0.05 s), extrapolated
from the steady rate after compilation. The JAX env alone (N = 1024, a scan of 100 steps of a linear
feedback, with and without the tracking protocol's disturbances) and the numpy vector env (N = 256)
complete the table.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")

import argparse
import datetime as _dt
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).parent))

from _common import background_jobs, load_avg, machine, write_section  # noqa: E402

CONFIGS = ROOT / "train" / "configs"
TRACKING = [{"reference_sampler": {"paper_probability": 0.2}}, {"start_states": {"theta": 0.04, "theta_dot": 0.1, "x": 0.02}},
            {"robot_randomization": {"bob_mass": [0.8, 1.2], "ground_friction": [0.7, 1.3]}},
            {"push": {"impulse": [0.01, 0.04], "probability": 0.5}}, {"observation_noise": {}}]


def sb3_run(config: str, seconds: float) -> dict:
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize

    from ewip_bullet.training.config import algorithm_class, build_policy_kwargs, load_config
    from ewip_bullet.training.sb3 import action_noise, make_train_vec_env

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    cfg = load_config(CONFIGS / config)
    venv = make_train_vec_env(cfg, 0)
    if cfg.normalize is not None:
        venv = VecNormalize(venv, gamma=cfg.hyperparams.get("gamma", 0.99), **cfg.normalize)
    hp = dict(cfg.hyperparams)
    if "policy_kwargs" in hp:
        hp["policy_kwargs"] = build_policy_kwargs(hp["policy_kwargs"])
    extra = {"action_noise": action_noise(cfg, 2)} if cfg.algo == "ddpg" else {}
    model = algorithm_class(cfg.algo)(cfg.policy, venv, seed=0, device="cpu", verbose=0, **extra, **hp)
    marks: list[tuple[float, int]] = []

    class Stop(BaseCallback):
        def _on_step(self) -> bool:
            now = time.perf_counter() - t0
            if not marks or now - marks[-1][0] > 1.0:
                marks.append((now, self.num_timesteps))
            return now < seconds

    model.learn(total_timesteps=10**9, callback=Stop())
    wall = time.perf_counter() - t0
    return _result(f"SB3 {cfg.algo.upper()} ({config})", cfg.algo, wall, model.num_timesteps, 0.0, marks)


def jax_run(config: str, seconds: float, algo: str | None = None, **overrides) -> dict:
    import jax

    from ewip_bullet.training.config import load_config
    from ewip_bullet.training.jax.trainer import learner_for, make_jax_env

    t0 = time.perf_counter()
    cfg = load_config(CONFIGS / config)
    if algo is not None:
        cfg.algo = algo
        cfg.hyperparams = {k: v for k, v in cfg.hyperparams.items() if not (algo == "sac" and k.startswith("learning_rate_"))}
        if algo == "sac":
            cfg.noise_type = None
        cfg.hyperparams.update(overrides)
    env = make_jax_env(cfg)
    learner = learner_for(cfg, env)
    st = learner.init(jax.random.key(0))
    chunk = max(1, 20_000 // learner.steps_per_iteration)
    run = jax.jit(learner.train_iterations, static_argnums=1, donate_argnums=0)
    marks: list[tuple[float, int]] = []
    compile_s = None
    while time.perf_counter() - t0 < seconds:
        st, rec = run(st, chunk)
        jax.block_until_ready(st)
        now = time.perf_counter() - t0
        compile_s = compile_s if compile_s is not None else now
        marks.append((now, int(st.steps)))
    wall = time.perf_counter() - t0
    return _result(f"jax {cfg.algo.upper()} ({config}{', ' + algo if algo else ''})", cfg.algo, wall, int(st.steps),
                   compile_s, marks)


def _result(name: str, algo: str, wall: float, steps: int, first_s: float, marks) -> dict:
    # The steady rate: from the mark past the first third (compilation and warm-up done) to the end.
    if len(marks) >= 3:
        (t_a, s_a), (t_b, s_b) = marks[len(marks) // 3], marks[-1]
        rate = (s_b - s_a) / max(t_b - t_a, 1e-9)
    else:
        rate = steps / wall
    budget = 10_000_000 if algo == "ppo" else 1_800_000
    return {"name": name, "algo": algo, "wall": wall, "steps": steps, "first": first_s, "rate": rate,
            "budget_min": (budget / rate) / 60 + (first_s or 0) / 60}


def env_alone(n: int, disturbances) -> float:
    import jax
    import jax.numpy as jnp

    from ewip_bullet.envs.jax_env import JaxEWIPEnv

    kw = dict(control_dt=0.01, error_history=6)
    if disturbances:
        kw.update(relative_observation=True, reference_preview=[10, 25, 50, 100])
    env = JaxEWIPEnv(n, disturbances=disturbances, **kw)
    s, _ = env.reset(jax.random.key(0))

    @jax.jit
    def run(s):
        def f(s, _):
            a = -0.5 * s.obs[:, 2:3] * jnp.ones((1, 2))
            s, _, r, _, _, _ = env.step(s, a)
            return s, r.sum()
        return jax.lax.scan(f, s, None, 100)

    out = run(s)
    jax.block_until_ready(out)
    best = 0.0
    for _ in range(3):
        t = time.perf_counter()
        out = run(out[0])
        jax.block_until_ready(out)
        best = max(best, n * 100 / (time.perf_counter() - t))
    return best


def numpy_env(n: int) -> float:
    from ewip_bullet.envs.vector import EWIPVectorEnv

    env = EWIPVectorEnv(n, control_dt=0.01, error_history=6, autoreset_mode="same_step")
    obs, _ = env.reset(seed=0)
    best = 0.0
    for _ in range(3):
        t = time.perf_counter()
        for _ in range(100):
            obs, *_ = env.step(-0.5 * obs[:, 2:3] * np.ones((1, 2)))
        best = max(best, n * 100 / (time.perf_counter() - t))
    return best


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seconds", type=float, default=60.0, help="wall-clock per learner, compile included")
    p.add_argument("--write", action="store_true", help="write the section of benchmarks/RESULTS.md")
    args = p.parse_args()
    jobs = background_jobs()
    rows = []
    for fn, a in ((sb3_run, ("ppo_eh_analytic.yaml",)), (jax_run, ("ppo_eh_fast.yaml",)),
                  (sb3_run, ("ddpg_eh_analytic.yaml",)), (jax_run, ("ddpg_eh_fast.yaml",))):
        rows.append(fn(*a, args.seconds))
        print(rows[-1], flush=True)
    rows.append(jax_run("ddpg_eh_fast.yaml", args.seconds, "td3", policy_delay=2, target_policy_noise=0.2))
    print(rows[-1], flush=True)
    rows.append(jax_run("ddpg_eh_fast.yaml", args.seconds, "sac", learning_rate=3e-4,
                        policy_kwargs={"net_arch": [128, 128], "log_std_init": -2.0}))
    print(rows[-1], flush=True)
    env_rows = [("JAX env, N = 1024, no disturbances", env_alone(1024, None)),
                ("JAX env, N = 1024, the tracking protocol's disturbances", env_alone(1024, TRACKING)),
                ("numpy EWIPVectorEnv, N = 256, no disturbances", numpy_env(256))]
    for r in env_rows:
        print(r, flush=True)
    base = {"ppo": rows[0]["steps"], "ddpg": rows[2]["steps"], "td3": rows[2]["steps"], "sac": rows[2]["steps"]}
    lines = ["## Fast learner: env steps per wall-clock minute", "",
             f"`{' '.join(['taskset -c 1 python benchmarks/bench_fast_learner.py', f'--seconds {args.seconds:g}'])}`, "
             f"{_dt.date.today()}; {machine('jax', 'stable-baselines3', 'torch')}; load {load_avg()}"
             + (f"; also running: {', '.join(jobs)}" if jobs else "") + ".", "",
             f"Each learner from scratch for {args.seconds:g} s of wall-clock on one core, compile time included, "
             "on its shipped config's settings (no evaluations or checkpoints). *× SB3*: env steps reached against "
             "SB3's on the same algorithm's config (TD3/SAC against SB3 DDPG). *paper budget*: minutes to 10 M PPO "
             "steps (10,000 episodes × 1,000) / 1.8 M DDPG steps (9,000 × 200) at the steady rate, plus the "
             "first chunk (compilation).", "",
             "| learner | env steps in the time | × SB3 | first chunk [s] | steady env steps/s | paper budget [min] |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['name']} | {r['steps']:,} | {r['steps'] / base[r['algo']]:.1f}× | "
                     f"{format(r['first'], '.1f') if r['first'] else '—'} | "
                     f"{r['rate']:,.0f} | {r['budget_min']:.1f} |")
    lines += ["", "| env alone | env steps/s |", "|---|---|"] + [f"| {n} | {v:,.0f} |" for n, v in env_rows]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.write:
        write_section(text, "## Fast learner: env steps per wall-clock minute", keep_notes=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
