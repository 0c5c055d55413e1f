"""DDPG, TD3 and SAC as one jitted program over the JAX env: Stable-Baselines3's algorithms.

The replay buffer lives in the scan's carry, as fixed arrays written in place (XLA updates a
``dynamic_update_slice`` of a loop carry without copying it), so a 1 M-transition buffer costs
memory, not time. Each iteration steps the N robots once, stores their N transitions and then
runs ``gradient_steps`` updates on minibatches drawn uniformly from the buffer (SB3's
``train_freq: 1`` with a vectorized env). As in SB3:

* DDPG is TD3 with one critic, no target-policy smoothing and no policy delay; the actor ends in
  tanh, the critics take ``concat(obs, action)``; torch's default init; Adam; Polyak averaging ``tau``;
* until ``learning_starts`` env steps the actions are uniform in [-1, 1] (SB3's warm-up); after it,
  DDPG/TD3 add ``noise_std`` Gaussian noise (clipped to [-1, 1]);
* SAC: a tanh-squashed Gaussian actor (mean and log-std heads on one MLP, log-std clipped to
  [-20, 2]), twin critics, the entropy coefficient learned towards −dim(action);
* timeouts are not terminations (``handle_timeout_termination``): the target bootstraps from the
  final observation; observations (and optionally rewards) are normalised with the running statistics
  at sampling time, as SB3's buffer does with ``VecNormalize``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

from .common import RunningStats, mlp_apply, mlp_init, normalize
from .common import distinct as _distinct
from .ppo import episode_record, new_tracker


@dataclass(frozen=True)
class OffPolicySettings:
    """Hyperparameters (SB3's names; defaults are SB3's DDPG/TD3 ones unless said)."""

    algo: str = "ddpg"                 # ddpg | td3 | sac
    learning_rate: float = 1e-3        # SAC's actor, critic and entropy coefficient
    learning_rate_actor: float = 1e-3  # DDPG/TD3
    learning_rate_critic: float = 1e-3
    buffer_size: int = 1_000_000
    learning_starts: int = 100
    batch_size: int = 256
    tau: float = 0.005
    gamma: float = 0.99
    gradient_steps: int = 1
    policy_delay: int = 1              # TD3: 2
    target_policy_noise: float = 0.0   # TD3: 0.2
    target_noise_clip: float = 0.5
    noise_std: float = 0.1             # DDPG/TD3 exploration
    noise_type: str = "normal"         # or "ornstein-uhlenbeck" (SB3's: θ 0.15, dt 0.01, reset per episode)
    net_arch: tuple[int, ...] = (400, 300)
    ent_coef_init: float = 1.0         # SAC ('auto_1.0')
    log_std_init: float = 0.0          # SAC: the initial bias of the log-std head
    norm_obs: bool = False
    norm_reward: bool = False
    clip_obs: float = 10.0
    clip_reward: float = 10.0
    norm_epsilon: float = 1e-8

    @property
    def n_critics(self) -> int:
        return 1 if self.algo == "ddpg" else 2


class Buffer(NamedTuple):
    obs: Any
    action: Any
    reward: Any
    next_obs: Any
    terminated: Any
    size: Any
    ptr: Any


class OffPolicyState(NamedTuple):
    actor: Any
    critics: Any          # list of critic MLPs
    actor_target: Any
    critics_target: Any
    log_alpha: Any
    opt_actor: Any
    opt_critic: Any
    opt_alpha: Any
    obs_stats: Any
    ret_stats: Any
    ret: Any
    buffer: Buffer
    env: Any
    obs: Any
    tracker: Any          # ppo.Tracker
    key: Any
    steps: Any
    updates: Any
    ou: Any               # (N, 2) Ornstein-Uhlenbeck noise state (zeros with Gaussian noise)


class OffPolicy:
    """DDPG / TD3 / SAC on a :class:`~ewip_bullet.envs.jax_env.JaxEWIPEnv` (see the module docstring)."""

    def __init__(self, env, settings: OffPolicySettings) -> None:
        import optax

        if settings.algo not in ("ddpg", "td3", "sac"):
            raise ValueError(f"algo must be ddpg, td3 or sac, got {settings.algo!r}")
        self.env, self.s, self.algo = env, settings, settings.algo
        n = env.num_envs
        self.capacity = max(n, settings.buffer_size // n * n)  # whole iterations: the write never wraps mid-batch
        lr_a = settings.learning_rate if settings.algo == "sac" else settings.learning_rate_actor
        lr_c = settings.learning_rate if settings.algo == "sac" else settings.learning_rate_critic
        self.tx_actor, self.tx_critic = optax.adam(lr_a), optax.adam(lr_c)
        self.tx_alpha = optax.adam(settings.learning_rate)

    @property
    def steps_per_iteration(self) -> int:
        return self.env.num_envs

    @property
    def action_dim(self) -> int:
        return self.env.action_dim

    def init(self, key) -> OffPolicyState:
        import jax
        import jax.numpy as jnp

        s, env = self.s, self.env
        dim, n = env.observation_dim, env.num_envs
        keys = jax.random.split(key, 4 + s.n_critics)
        n_act = self.action_dim
        out = 2 * n_act if s.algo == "sac" else n_act
        actor = mlp_init(keys[0], (dim, *s.net_arch, out), orthogonal=False)
        if s.algo == "sac":
            actor[-1]["b"] = actor[-1]["b"].at[n_act:].set(s.log_std_init)
        critics = [mlp_init(keys[4 + i], (dim + n_act, *s.net_arch, 1), orthogonal=False) for i in range(s.n_critics)]
        env_state, obs = env.reset(keys[1])
        c = self.capacity
        buf = Buffer(jnp.zeros((c, dim), jnp.float32), jnp.zeros((c, n_act), jnp.float32), jnp.zeros(c, jnp.float32),
                     jnp.zeros((c, dim), jnp.float32), jnp.zeros(c, jnp.bool_), jnp.asarray(0, jnp.int32),
                     jnp.asarray(0, jnp.int32))
        log_alpha = jnp.log(jnp.asarray(s.ent_coef_init, jnp.float32))
        tracker = new_tracker(env)
        copy = lambda tree: jax.tree.map(jnp.copy, tree)  # noqa: E731  (targets are their own buffers)
        return _distinct(OffPolicyState(actor, critics, copy(actor), copy(critics), log_alpha, self.tx_actor.init(actor),
                              self.tx_critic.init(critics), self.tx_alpha.init(log_alpha),
                              RunningStats.create((dim,)), RunningStats.create(()), jnp.zeros(n), buf, env_state, obs,
                              tracker, keys[2], jnp.asarray(0, jnp.int32), jnp.asarray(0, jnp.int32), jnp.zeros((n, n_act))))

    # ---------------------------------------------------------------- networks
    def _norm(self, stats, obs):
        return normalize(stats if self.s.norm_obs else None, obs, self.s.clip_obs, self.s.norm_epsilon)

    def actor_layers(self, st: OffPolicyState):
        """The deterministic actor (SAC: the mean head), ending in tanh, as exported."""
        if self.s.algo != "sac":
            return st.actor
        last = st.actor[-1]
        n_act = self.action_dim
        return [*st.actor[:-1], {"w": last["w"][:, :n_act], "b": last["b"][:n_act]}]

    def policy_mean(self, actor_layers, obs_stats, obs):
        import jax.numpy as jnp

        return jnp.tanh(mlp_apply(actor_layers, self._norm(obs_stats, obs), "relu"))

    def _q(self, critic, obs, action):
        import jax.numpy as jnp

        return mlp_apply(critic, jnp.concatenate([obs, action], axis=-1), "relu")[:, 0]

    def _sac_sample(self, actor, obs, key):
        import jax
        import jax.numpy as jnp

        out = mlp_apply(actor, obs, "relu")
        n_act = self.action_dim
        mean, log_std = out[:, :n_act], jnp.clip(out[:, n_act:], -20.0, 2.0)
        u = mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape)
        a = jnp.tanh(u)
        logp = jnp.sum(-0.5 * ((u - mean) / jnp.exp(log_std)) ** 2 - log_std - 0.5 * jnp.log(2 * jnp.pi), axis=-1)
        logp = logp - jnp.sum(jnp.log(1.0 - a * a + 1e-6), axis=-1)
        return a, logp

    # ------------------------------------------------------------------ update
    def _update(self, st: OffPolicyState, key):
        import jax
        import jax.numpy as jnp
        import optax

        s, buf = self.s, st.buffer
        k_idx, k_noise, k_next, k_pi = jax.random.split(key, 4)
        idx = jax.random.randint(k_idx, (s.batch_size,), 0, jnp.maximum(buf.size, 1))
        obs, nxt = self._norm(st.obs_stats, buf.obs[idx]), self._norm(st.obs_stats, buf.next_obs[idx])
        action, reward, term = buf.action[idx], buf.reward[idx], buf.terminated[idx]
        if s.norm_reward:
            reward = jnp.clip(reward / jnp.sqrt(st.ret_stats.var + s.norm_epsilon), -s.clip_reward, s.clip_reward)
        alpha = jnp.exp(st.log_alpha)
        # The target.
        if s.algo == "sac":
            a_next, logp_next = self._sac_sample(st.actor, nxt, k_next)
            q_next = jnp.min(jnp.stack([self._q(c, nxt, a_next) for c in st.critics_target]), axis=0) - alpha * logp_next
        else:
            a_next = jnp.tanh(mlp_apply(st.actor_target, nxt, "relu"))
            if s.target_policy_noise > 0:
                noise = jnp.clip(s.target_policy_noise * jax.random.normal(k_noise, a_next.shape),
                                 -s.target_noise_clip, s.target_noise_clip)
                a_next = jnp.clip(a_next + noise, -1.0, 1.0)
            q_next = jnp.min(jnp.stack([self._q(c, nxt, a_next) for c in st.critics_target]), axis=0)
        target = jax.lax.stop_gradient(reward + s.gamma * (1.0 - term) * q_next)

        def critic_loss(critics):
            return sum(0.5 * jnp.mean((self._q(c, obs, action) - target) ** 2) for c in critics)

        grads = jax.grad(critic_loss)(st.critics)
        upd, opt_critic = self.tx_critic.update(grads, st.opt_critic, st.critics)
        critics = optax.apply_updates(st.critics, upd)

        def actor_loss(actor):
            if s.algo == "sac":
                a, logp = self._sac_sample(actor, obs, k_pi)
                q = jnp.min(jnp.stack([self._q(c, obs, a) for c in critics]), axis=0)
                return jnp.mean(alpha * logp - q), logp
            a = jnp.tanh(mlp_apply(actor, obs, "relu"))
            return -jnp.mean(self._q(critics[0], obs, a)), jnp.zeros(obs.shape[0])

        def do_actor(_):
            (_, logp), g = jax.value_and_grad(actor_loss, has_aux=True)(st.actor)
            u, opt_actor = self.tx_actor.update(g, st.opt_actor, st.actor)
            actor = optax.apply_updates(st.actor, u)
            log_alpha, opt_alpha = st.log_alpha, st.opt_alpha
            if s.algo == "sac":  # towards the target entropy −dim(action)
                g_alpha = jax.grad(lambda la: -jnp.mean(la * jax.lax.stop_gradient(logp - float(self.action_dim))))(st.log_alpha)
                u_alpha, opt_alpha = self.tx_alpha.update(g_alpha, st.opt_alpha, st.log_alpha)
                log_alpha = optax.apply_updates(st.log_alpha, u_alpha)
            polyak = lambda t, p: jax.tree.map(lambda a, b: (1 - s.tau) * a + s.tau * b, t, p)  # noqa: E731
            actor_target = polyak(st.actor_target, actor) if s.algo != "sac" else st.actor_target
            return actor, opt_actor, log_alpha, opt_alpha, actor_target, polyak(st.critics_target, critics)

        def skip(_):
            return st.actor, st.opt_actor, st.log_alpha, st.opt_alpha, st.actor_target, st.critics_target

        if s.policy_delay > 1:
            out = jax.lax.cond(st.updates % s.policy_delay == 0, do_actor, skip, None)
        else:
            out = do_actor(None)
        actor, opt_actor, log_alpha, opt_alpha, actor_target, critics_target = out
        return st._replace(actor=actor, critics=critics, actor_target=actor_target, critics_target=critics_target,
                           log_alpha=log_alpha, opt_actor=opt_actor, opt_critic=opt_critic, opt_alpha=opt_alpha,
                           updates=st.updates + 1)

    # --------------------------------------------------------------- iteration
    def iteration(self, st: OffPolicyState, _=None):
        import jax
        import jax.numpy as jnp

        s, env = self.s, self.env
        key, k_act, k_rand, k_upd = jax.random.split(st.key, 4)
        obs_stats = st.obs_stats.update(st.obs) if s.norm_obs else st.obs_stats
        obs_n = self._norm(obs_stats, st.obs)
        ou = st.ou
        if s.algo == "sac":
            action, _ = self._sac_sample(st.actor, obs_n, k_act)
        else:
            mean = jnp.tanh(mlp_apply(st.actor, obs_n, "relu"))
            white = jax.random.normal(k_act, mean.shape)
            if s.noise_type == "ornstein-uhlenbeck":
                ou = st.ou + 0.15 * (0.0 - st.ou) * 1e-2 + s.noise_std * jnp.sqrt(1e-2) * white
                action = jnp.clip(mean + ou, -1.0, 1.0)
            else:
                ou = st.ou
                action = jnp.clip(mean + s.noise_std * white, -1.0, 1.0)
        warmup = st.steps < s.learning_starts
        action = jnp.where(warmup, jax.random.uniform(k_rand, action.shape, minval=-1.0, maxval=1.0), action)
        env_state, obs, reward, terminated, truncated, info = env.step(st.env, action)
        done = terminated | truncated
        tracker, record = episode_record(st.tracker, reward, info, done, terminated, env)
        ret_stats, ret = st.ret_stats, st.ret
        if s.norm_reward:
            ret = ret * s.gamma + reward
            ret_stats = ret_stats.update(ret)
            ret = jnp.where(done, 0.0, ret)
        b = st.buffer
        put = lambda arr, rows: jax.lax.dynamic_update_slice_in_dim(arr, rows.astype(arr.dtype), b.ptr, 0)  # noqa: E731
        buffer = Buffer(put(b.obs, st.obs), put(b.action, action), put(b.reward, reward),
                        put(b.next_obs, info["final_obs"]), put(b.terminated, terminated),
                        jnp.minimum(b.size + env.num_envs, self.capacity), (b.ptr + env.num_envs) % self.capacity)
        st = st._replace(obs_stats=obs_stats, ret_stats=ret_stats, ret=ret, buffer=buffer, env=env_state, obs=obs,
                         tracker=tracker, key=key, steps=st.steps + env.num_envs, ou=ou * ~done[:, None])

        def learn(st):
            return jax.lax.fori_loop(0, s.gradient_steps, lambda i, x: self._update(x, jax.random.fold_in(k_upd, i)), st)

        st = jax.lax.cond(st.steps >= s.learning_starts, learn, lambda x: x, st)
        return st, record

    def train_iterations(self, st: OffPolicyState, n: int):
        import jax

        return jax.lax.scan(self.iteration, st, None, n)
