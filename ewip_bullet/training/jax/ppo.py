"""PPO as one jitted program over the JAX env: Stable-Baselines3's algorithm and defaults.

What SB3's ``PPO`` + ``VecNormalize`` do, and so this does: a state-independent Gaussian policy
(``log_std_init``) and a separate value network (orthogonal init, gains √2 / 0.01 / 1, Adam with
ε = 1e-5), rollouts of ``n_steps`` × N robots, GAE(λ), ``n_epochs`` passes over shuffled minibatches
of ``batch_size`` with per-minibatch advantage normalisation, the clipped surrogate, an unclipped
value loss, gradient clipping at ``max_grad_norm``; timeouts bootstrapped with γ·V(final obs);
observations and rewards normalised by running statistics updated every step. Not implemented:
gSDE (``use_sde``), value clipping (``clip_range_vf``), schedules.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

from .common import RunningStats, mlp_apply, mlp_init, normalize
from .common import distinct as _distinct

def new_tracker(env):
    """Zeroed trackers for ``env``'s robots: the env names the reward terms it logs (``env.reward_terms``)."""
    import jax.numpy as jnp

    n = env.num_envs
    return Tracker(jnp.zeros(n), jnp.zeros(n, jnp.int32), jnp.zeros(n), jnp.zeros((n, len(env.reward_terms))))


@dataclass(frozen=True)
class PPOSettings:
    """The learner's hyperparameters (SB3's names and defaults)."""

    learning_rate: float = 3e-4
    n_steps: int = 2048
    batch_size: int = 64
    n_epochs: int = 10
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    normalize_advantage: bool = True
    pi_arch: tuple[int, ...] = (64, 64)
    vf_arch: tuple[int, ...] = (64, 64)
    activation: str = "tanh"
    log_std_init: float = 0.0
    norm_obs: bool = False
    norm_reward: bool = False
    clip_obs: float = 10.0
    clip_reward: float = 10.0
    norm_epsilon: float = 1e-8


class Tracker(NamedTuple):
    """Per-robot sums of the running episode (for ``episodes.csv``)."""

    ret: Any
    length: Any
    sq_err: Any
    terms: Any  # (N, len(env.reward_terms))


class PPOState(NamedTuple):
    actor: Any
    log_std: Any
    critic: Any
    opt: Any
    obs_stats: Any
    ret_stats: Any
    ret: Any          # running discounted return (reward normalisation)
    env: Any
    obs: Any          # the last raw observation (N, dim)
    tracker: Tracker
    key: Any
    steps: Any        # env steps so far


def episode_record(tracker: Tracker, reward, info, done, terminated, env):
    """Add this step to the trackers; returns the new trackers and the record of episodes ending now (``env``'s
    reward terms and episode error, ``env.reward_terms`` and ``env.episode_error``)."""
    import jax.numpy as jnp

    terms = jnp.stack([info[k] for k in env.reward_terms], axis=-1)
    error = info[env.episode_error]
    error = jnp.where(jnp.isfinite(error), error, 0.0)   # a blown-up step has no error (its episode ends there)
    t = Tracker(tracker.ret + reward, tracker.length + 1, tracker.sq_err + error ** 2, tracker.terms + terms)
    record = {"done": done, "terminated": terminated, "return": t.ret, "length": t.length,
              "rms_x": jnp.sqrt(t.sq_err / jnp.maximum(t.length, 1)), "terms": t.terms}
    keep = ~done
    t = Tracker(t.ret * keep, t.length * keep, t.sq_err * keep, t.terms * keep[:, None])
    return t, record


class PPO:
    """PPO on a :class:`~ewip_bullet.envs.jax_env.JaxEWIPEnv`. :meth:`init` makes the state and
    :meth:`train_iterations` (jitted) runs rollouts and updates; :meth:`actor_layers` is the
    deterministic actor (the Gaussian mean, clipped to [-1, 1] by the env), as exported."""

    algo = "ppo"

    def __init__(self, env, settings: PPOSettings) -> None:
        import optax

        self.env, self.s = env, settings
        n = env.num_envs * settings.n_steps
        if n % settings.batch_size:
            raise ValueError(f"n_steps × n_envs = {n} must be a multiple of batch_size = {settings.batch_size}")
        self.rollout_size = n
        self.tx = optax.chain(optax.clip_by_global_norm(settings.max_grad_norm),
                              optax.adam(settings.learning_rate, eps=1e-5))

    @property
    def steps_per_iteration(self) -> int:
        return self.rollout_size

    def init(self, key) -> PPOState:
        import jax
        import jax.numpy as jnp

        s, env = self.s, self.env
        k_env, k_a, k_c, key = jax.random.split(key, 4)
        dim = env.observation_dim
        n_act = env.action_dim
        actor = mlp_init(k_a, (dim, *s.pi_arch, n_act), out_gain=0.01)
        critic = mlp_init(k_c, (dim, *s.vf_arch, 1), out_gain=1.0)
        log_std = jnp.full(n_act, s.log_std_init)
        env_state, obs = env.reset(k_env)
        n = env.num_envs
        tracker = new_tracker(env)
        return _distinct(PPOState(actor, log_std, critic, self.tx.init((actor, log_std, critic)), RunningStats.create((dim,)),
                        RunningStats.create(()), jnp.zeros(n), env_state, obs, tracker, key, jnp.asarray(0)))

    def actor_layers(self, state: PPOState):
        return state.actor

    def policy_mean(self, actor, obs_stats, obs):
        """The deterministic action for raw observations (the export's forward pass)."""
        import jax.numpy as jnp

        x = normalize(obs_stats if self.s.norm_obs else None, obs, self.s.clip_obs, self.s.norm_epsilon)
        return jnp.clip(mlp_apply(actor, x, self.s.activation), -1.0, 1.0)

    # ----------------------------------------------------------------- rollout
    def _norm_obs(self, stats, obs):
        return normalize(stats if self.s.norm_obs else None, obs, self.s.clip_obs, self.s.norm_epsilon)

    def _rollout(self, st: PPOState):
        import jax
        import jax.numpy as jnp

        s, env = self.s, self.env

        def one(st: PPOState, _):
            key, k_act = jax.random.split(st.key)
            obs_stats = st.obs_stats.update(st.obs) if s.norm_obs else st.obs_stats
            obs_n = self._norm_obs(obs_stats, st.obs)
            mean = mlp_apply(st.actor, obs_n, s.activation)
            std = jnp.exp(st.log_std)
            action = mean + std * jax.random.normal(k_act, mean.shape)
            logp = _log_prob(action, mean, st.log_std)
            value = mlp_apply(st.critic, obs_n, s.activation)[:, 0]
            env_state, obs, reward, terminated, truncated, info = env.step(st.env, jnp.clip(action, -1.0, 1.0))
            done = terminated | truncated
            tracker, record = episode_record(st.tracker, reward, info, done, terminated, self.env)
            ret_stats, ret = st.ret_stats, st.ret
            r = reward
            if s.norm_reward:
                ret = ret * s.gamma + reward
                ret_stats = ret_stats.update(ret[:, None].reshape(-1))
                r = jnp.clip(reward / jnp.sqrt(ret_stats.var + s.norm_epsilon), -s.clip_reward, s.clip_reward)
                ret = jnp.where(done, 0.0, ret)
            # A timeout is not an end: bootstrap from the value of the last observation (as SB3).
            final_v = mlp_apply(st.critic, self._norm_obs(obs_stats, info["final_obs"]), s.activation)[:, 0]
            r = r + s.gamma * final_v * (truncated & ~terminated)
            new = st._replace(obs_stats=obs_stats, ret_stats=ret_stats, ret=ret, env=env_state, obs=obs,
                              tracker=tracker, key=key, steps=st.steps + env.num_envs)
            return new, ((obs_n, action, logp, value, r, done), record)

        st, (batch, records) = jax.lax.scan(one, st, None, s.n_steps)
        last_v = mlp_apply(st.critic, self._norm_obs(st.obs_stats, st.obs), s.activation)[:, 0]
        return st, batch, last_v, records

    def _gae(self, values, rewards, dones, last_v):
        import jax
        import jax.numpy as jnp

        s = self.s
        next_values = jnp.concatenate([values[1:], last_v[None]], axis=0)

        def back(adv, x):
            v, nv, r, d = x
            delta = r + s.gamma * nv * (1.0 - d) - v
            adv = delta + s.gamma * s.gae_lambda * (1.0 - d) * adv
            return adv, adv

        _, adv = jax.lax.scan(back, jnp.zeros_like(last_v), (values, next_values, rewards, dones.astype(values.dtype)),
                              reverse=True)
        return adv, adv + values

    # ------------------------------------------------------------------ update
    def _loss(self, params, obs, action, old_logp, adv, returns):
        import jax.numpy as jnp

        s = self.s
        actor, log_std, critic = params
        mean = mlp_apply(actor, obs, s.activation)
        logp = _log_prob(action, mean, log_std)
        if s.normalize_advantage:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        ratio = jnp.exp(logp - old_logp)
        pg = -jnp.minimum(adv * ratio, adv * jnp.clip(ratio, 1 - s.clip_range, 1 + s.clip_range)).mean()
        v = mlp_apply(critic, obs, s.activation)[:, 0]
        vf = jnp.mean((returns - v) ** 2)
        entropy = jnp.sum(log_std + 0.5 * math.log(2 * math.pi * math.e))
        return pg + s.vf_coef * vf - s.ent_coef * entropy, (pg, vf)

    def _update(self, st: PPOState, batch, adv, returns):
        import jax
        import jax.numpy as jnp
        import optax

        s = self.s
        obs, action, logp, _, _, _ = batch
        flat = [a.reshape((self.rollout_size,) + a.shape[2:]) for a in (obs, action, logp, adv, returns)]
        n_mb = self.rollout_size // s.batch_size
        grad_fn = jax.value_and_grad(self._loss, has_aux=True)

        def epoch(carry, key):
            params, opt = carry
            perm = jax.random.permutation(key, self.rollout_size)
            mbs = [a[perm].reshape((n_mb, s.batch_size) + a.shape[1:]) for a in flat]

            def minibatch(carry, mb):
                params, opt = carry
                (loss, aux), grads = grad_fn(params, *mb)
                updates, opt = self.tx.update(grads, opt, params)
                return (optax.apply_updates(params, updates), opt), loss

            (params, opt), losses = jax.lax.scan(minibatch, (params, opt), mbs)
            return (params, opt), losses.mean()

        key, sub = jax.random.split(st.key)
        (params, opt), losses = jax.lax.scan(epoch, ((st.actor, st.log_std, st.critic), st.opt),
                                             jax.random.split(sub, s.n_epochs))
        actor, log_std, critic = params
        return st._replace(actor=actor, log_std=log_std, critic=critic, opt=opt, key=key), jnp.mean(losses)

    def iteration(self, st: PPOState, _=None):
        st, batch, last_v, records = self._rollout(st)
        _, _, _, values, rewards, dones = batch
        adv, returns = self._gae(values, rewards, dones, last_v)
        st, loss = self._update(st, batch, adv, returns)
        return st, records

    def train_iterations(self, st: PPOState, n: int):
        """``n`` rollout-and-update iterations; returns the state and the episode records
        (``(n, n_steps, N)`` arrays: ``done``, ``return`` … of the episodes that end at each step)."""
        import jax

        return jax.lax.scan(self.iteration, st, None, n)


def _log_prob(action, mean, log_std):
    import jax.numpy as jnp

    z = (action - mean) / jnp.exp(log_std)
    return jnp.sum(-0.5 * z * z - log_std - 0.5 * math.log(2 * math.pi), axis=-1)
