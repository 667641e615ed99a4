"""One actor-critic core for SAC, TD3 and DDPG (and their HER variants), for one seed.

The algorithms differ only in a few traits of the same update:

* SAC: a tanh-squashed Gaussian actor, twin critics, soft targets with an entropy bonus whose
  temperature is tuned to a target entropy of ``-action_size``;
* TD3: a deterministic tanh actor with Gaussian exploration, twin critics, clipped noise on the
  target action (target policy smoothing), actor and targets updated every ``policy_delay``
  critic steps;
* DDPG: TD3 with one critic, no target noise and no delay.

One chunk is one jitted ``lax.scan`` over iterations; an iteration steps ``num_envs`` envs
``collect_steps`` times into the replay buffer, then takes ``grad_steps`` gradient steps
(update-to-data ratio ``grad_steps / collect_steps`` per env-step batch). For the first
``learning_starts`` env steps actions are uniform and no update is applied. Targets bootstrap
from ``info['final_obs']`` and are cut only at true terminations (time limits bootstrap).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from hardware import widowx
from hardware.observation import DICT_LAYOUTS
from hardware.validation import (
    Together,
    at_least,
    divides,
    fraction,
    one_of,
    option,
    positive,
    validate,
)
from mjx_reach.errors import ConfigError
from train import her, replay
from train.common import (
    AlgoConfig,
    PolicyExport,
    episode_stats,
    learning_rate,
    obs_size,
    policy_input,
    stack_trees,
    summarise_chunk,
)
from train.networks import ACTIVATION_RULE, HIDDEN_RULE, MLP, mlp_layers
from train.normalization import RunningStats

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0


@dataclass
class OffPolicyConfig(AlgoConfig):
    """Settings every off-policy trainer reads; each algorithm's config adds its own."""

    num_envs: int = option(1024, at_least(1))
    collect_steps: int = option(1, at_least(1))  # env-step batches per iteration
    # gradient steps per iteration (UTD = grad_steps / collect_steps)
    grad_steps: int = option(1, at_least(1))
    iterations_per_chunk: int = option(50, at_least(1))
    # transitions (rows = buffer_size // num_envs)
    buffer_size: int = option(1_000_000, at_least(1))
    batch_size: int = option(512, at_least(1))
    learning_starts: int = option(10_000, at_least(0))  # env steps of uniform actions first
    hidden: tuple[int, ...] = option((256, 256), HIDDEN_RULE)
    activation: str = option("relu", ACTIVATION_RULE)
    normalize_obs: bool = option(True)
    n_critics: int = option(2, at_least(1))
    policy_delay: int = option(1, at_least(1))  # critic steps per actor step
    actor_lr: float = option(3e-4, positive())
    critic_lr: float = option(3e-4, positive())
    gamma: float = option(0.99, fraction(low_open=True))
    tau: float = option(0.005, fraction(low_open=True))
    # AR(1) coefficient of the exploration noise within an episode
    noise_correlation: float = option(0.0, fraction(high_open=True))
    reward_scale: float = option(1.0, positive())
    # actor penalty on its pre-tanh mean: keeps tanh out of saturation
    action_l2: float = option(0.0, at_least(0))
    # linear: the actor's, critics' (and SAC temperature's) learning rates fall to 0 over the
    # run's updates, as the on-policy trainers' do; constant: SB2/SB3's off-policy rule
    lr_schedule: str = option("constant", one_of("linear", "constant"))
    # the schedule's length in iterations (``with_budget``)
    total_iterations: int = option(0, at_least(0), filled="total_steps")

    DYNAMIC = (
        "actor_lr",
        "critic_lr",
        "gamma",
        "tau",
        "noise_correlation",
        "reward_scale",
        "action_l2",
    )
    TOGETHER = (
        divides("policy_delay", "grad_steps"),
        Together(
            ("buffer_size", "num_envs"),
            lambda c: (
                None
                if c.buffer_size >= c.num_envs
                else f"buffer_size={c.buffer_size} must be at least num_envs={c.num_envs}"
            ),
        ),
    )

    @property
    def steps_per_iteration(self) -> int:
        return self.num_envs * self.collect_steps

    def with_budget(self, total_steps: int):
        """This config with the learning-rate schedule spanning ``total_steps`` env steps."""
        iterations = -(-total_steps // self.steps_per_iteration)
        return dataclasses.replace(self, total_iterations=iterations)


@dataclass
class SACConfig(OffPolicyConfig):
    """SAC: twin critics and a squashed Gaussian actor whose entropy temperature is tuned."""

    alpha_lr: float = option(3e-4, positive())
    init_alpha: float = option(1.0, positive())

    DYNAMIC = OffPolicyConfig.DYNAMIC + ("alpha_lr", "init_alpha")


@dataclass
class DeterministicConfig(OffPolicyConfig):
    """TD3 and DDPG: a deterministic actor, Gaussian exploration and target-action noise."""

    exploration_noise: float = option(0.1, at_least(0))
    target_noise: float = option(0.0, at_least(0))
    noise_clip: float = option(0.5, at_least(0))

    DYNAMIC = OffPolicyConfig.DYNAMIC + ("exploration_noise", "target_noise", "noise_clip")


@dataclass
class TD3Config(DeterministicConfig):
    """TD3 defaults: twin critics, target smoothing noise, actor every second critic step."""

    policy_delay: int = 2
    collect_steps: int = 2
    grad_steps: int = 2
    target_noise: float = 0.2
    actor_lr: float = 1e-3
    critic_lr: float = 1e-3


@dataclass
class DDPGConfig(DeterministicConfig):
    """DDPG defaults: one critic, no target noise, no delay."""

    n_critics: int = 1
    actor_lr: float = 1e-3
    critic_lr: float = 1e-3


@dataclass
class Hindsight:
    """The HER variants' relabelling (``train.her``): what goal replaces a sampled one."""

    her_strategy: str = option("future", one_of(*her.STRATEGIES))
    her_k: float = option(4.0, at_least(0))  # hindsight goals per real one
    # normalise desired goals with statistics that count the hindsight goals (achieved goals,
    # her_k per real goal) the critic trains on, not the env's goals alone: on a fixed goal those
    # have no spread, and every relabelled goal lands at the clip
    her_goal_stats: bool = option(False)


@dataclass
class SACHERConfig(Hindsight, SACConfig):
    """SAC with hindsight goal relabelling."""


@dataclass
class TD3HERConfig(Hindsight, TD3Config):
    """TD3 with hindsight goal relabelling."""


@struct.dataclass
class OffPolicyState:
    actor: dict
    critic: dict  # params stacked over the critic ensemble (leading axis n_critics)
    target_critic: dict
    target_actor: dict | None  # None for SAC (its targets use the online actor)
    log_alpha: jax.Array | None  # SAC's temperature; None for the deterministic actors
    actor_opt: optax.OptState
    critic_opt: optax.OptState
    alpha_opt: optax.OptState | None
    obs_stats: RunningStats
    env_state: object
    noise: jax.Array  # (num_envs, act_dim) standard-normal exploration noise, AR(1) in time
    buffer: replay.Replay
    key: jax.Array
    env_steps: jax.Array
    grad_steps: jax.Array


def squashed_gaussian(mean, log_std, noise):
    """A tanh-squashed Gaussian sample and its log-probability (with the tanh Jacobian)."""
    u = mean + jnp.exp(log_std) * noise
    log_prob = jnp.sum(-0.5 * noise**2 - log_std - 0.5 * jnp.log(2 * jnp.pi), -1)
    log_det = jnp.sum(2.0 * (jnp.log(2.0) - u - jax.nn.softplus(-2.0 * u)), -1)
    return jnp.tanh(u), log_prob - log_det


def polyak(target, online, tau):
    return jax.tree.map(lambda t, o: (1.0 - tau) * t + tau * o, target, online)


def make_networks(cfg: OffPolicyConfig, act_dim: int, stochastic: bool):
    """(actor, critic) MLPs; the SAC actor outputs mean and log-std, the others the mean."""
    actor = MLP(cfg.hidden, act_dim * (2 if stochastic else 1), cfg.activation, output_scale=0.01)
    critic = MLP(cfg.hidden, 1, cfg.activation, output_scale=1.0)
    return actor, critic


def make_losses(actor_net: MLP, critic_net: MLP, act_dim: int, stochastic: bool):
    """Pure loss functions ``(params, batch, ..., hyper, key) -> (loss, info)`` and ``sample``.

    ``batch`` holds normalized ``obs``/``next_obs``, ``action``, ``reward`` (scaled) and
    ``termination``. ``sample(actor, obs, noise)`` gives (action, log_prob) for standard-normal
    ``noise``, which the collector draws itself (it may be correlated in time).
    """

    def q_values(critic, obs, action):
        x = jnp.concatenate([obs, action], -1)
        return jax.vmap(lambda p: critic_net.apply(p, x)[..., 0])(critic)  # (n_critics, B)

    def first_q(critic, obs, action):
        """The first critic's Q alone (TD3/DDPG's actor maximises only it)."""
        x = jnp.concatenate([obs, action], -1)
        return critic_net.apply(jax.tree.map(lambda p: p[0], critic), x)[..., 0]

    def policy_from_output(out, noise):
        """(action, log_prob) from the actor's raw output and standard-normal ``noise``;
        deterministic actors ignore the noise and log 0."""
        if not stochastic:
            return jnp.tanh(out), jnp.zeros(out.shape[:-1])
        mean, log_std = out[..., :act_dim], jnp.clip(out[..., act_dim:], LOG_STD_MIN, LOG_STD_MAX)
        return squashed_gaussian(mean, log_std, noise)

    def sample(actor, obs, noise):
        return policy_from_output(actor_net.apply(actor, obs), noise)

    def policy(actor, obs, key):
        return sample(actor, obs, jax.random.normal(key, obs.shape[:-1] + (act_dim,)))

    def critic_loss(critic, target_critic, target_actor, log_alpha, batch, hyper, key):
        nxt = batch["next_obs"]
        if stochastic:
            next_action, next_logp = policy(target_actor, nxt, key)
            bonus = -jnp.exp(log_alpha) * next_logp
        else:
            next_action = policy(target_actor, nxt, key)[0]
            noise = hyper["target_noise"] * jax.random.normal(key, next_action.shape)
            noise = jnp.clip(noise, -hyper["noise_clip"], hyper["noise_clip"])
            next_action = jnp.clip(next_action + noise, -1.0, 1.0)
            bonus = 0.0
        next_q = q_values(target_critic, nxt, next_action).min(0) + bonus
        target = batch["reward"] + hyper["gamma"] * (1.0 - batch["termination"]) * next_q
        target = jax.lax.stop_gradient(target)
        q = q_values(critic, batch["obs"], batch["action"])
        loss = 0.5 * jnp.mean((q - target) ** 2, axis=1).sum()
        return loss, {"critic_loss": loss, "q": q.mean(), "target_q": target.mean()}

    def actor_loss(actor, critic, log_alpha, batch, hyper, key):
        """Maximise Q (SAC: minus the entropy cost) with an L2 cost on the pre-tanh mean.

        Without that cost a deterministic actor drifts into tanh's flat tails (bang-bang
        actions whose gradient vanishes), which overshoots the goal by a whole action step.
        """
        out = actor_net.apply(actor, batch["obs"])
        noise = jax.random.normal(key, out.shape[:-1] + (act_dim,))
        action, logp = policy_from_output(out, noise)
        if stochastic:
            q = q_values(critic, batch["obs"], action).min(0)
            loss = jnp.mean(jnp.exp(log_alpha) * logp - q)
        else:  # the other critics' forward and backward passes would be thrown away
            loss = -jnp.mean(first_q(critic, batch["obs"], action))
        pre_tanh = out[..., :act_dim]
        loss = loss + hyper["action_l2"] * jnp.mean(jnp.sum(pre_tanh**2, -1))
        info = {"actor_loss": loss, "entropy": -logp.mean(), "pre_tanh": jnp.abs(pre_tanh).mean()}
        return loss, info

    def alpha_loss(log_alpha, entropy):
        """Temperature loss: raise alpha while the entropy is below the target ``-act_dim``."""
        loss = log_alpha * jax.lax.stop_gradient(entropy + act_dim)
        return loss, {"alpha_loss": loss, "alpha": jnp.exp(log_alpha)}

    return {"critic": critic_loss, "actor": actor_loss, "alpha": alpha_loss, "sample": sample}


class OffPolicy:
    """The shared trainer (``train.common.Trainer``); subclasses set the algorithm traits."""

    name = "offpolicy"
    Config = OffPolicyConfig
    stochastic = False  # SAC's squashed Gaussian actor and entropy tuning
    use_her = False

    def __init__(self, env, config: OffPolicyConfig):
        self.env = env
        self.cfg = validate(config, what=f"{self.name} config")
        self.obs_dim = obs_size(env)
        self.act_dim = env.action_size
        if self.use_her and env.config.obs not in DICT_LAYOUTS:
            raise ConfigError(
                f"{self.name} relabels goals: train it with obs='dict' or 'dict_base', "
                f"not {env.config.obs!r}"
            )
        self.rows = max(1, config.buffer_size // config.num_envs)
        self.actor_net, self.critic_net = make_networks(config, self.act_dim, self.stochastic)
        self.losses = make_losses(self.actor_net, self.critic_net, self.act_dim, self.stochastic)
        self.steps_per_chunk = config.steps_per_iteration * config.iterations_per_chunk

    # --- set-up ------------------------------------------------------------------------------

    def _optimisers(self, hyper):
        """Actor, critic and (SAC only, else None) temperature optimisers."""
        critic_updates, actor_updates = self.run_updates()
        schedule = self.cfg.lr_schedule
        return (
            optax.adam(learning_rate(hyper["actor_lr"], schedule, actor_updates)),
            optax.adam(learning_rate(hyper["critic_lr"], schedule, critic_updates)),
            optax.adam(learning_rate(hyper["alpha_lr"], schedule, actor_updates))
            if self.stochastic
            else None,
        )

    def run_updates(self) -> tuple[int, int]:
        """Critic and actor (= temperature) steps of a whole run: those of its iterations past
        ``learning_starts`` (the warm-up's are discarded); 0 without a budget."""
        cfg = self.cfg
        if not cfg.total_iterations:
            return 0, 0
        warm_up = max(0, -(-cfg.learning_starts // cfg.steps_per_iteration) - 1)
        critic = max(1, cfg.total_iterations - warm_up) * cfg.grad_steps
        return critic, critic // cfg.policy_delay

    def init(self, key, hyper) -> OffPolicyState:
        k_actor, k_critic, k_env, k_noise, key = jax.random.split(key, 5)
        obs = jnp.zeros((self.obs_dim,))
        actor = self.actor_net.init(k_actor, obs)
        critic_in = jnp.zeros((self.obs_dim + self.act_dim,))
        keys = jax.random.split(k_critic, self.cfg.n_critics)
        # one init per critic, stacked: a vmapped init batches the orthogonal initialisers' QR,
        # which can deadlock on the CPU (train.common.init_batch says why)
        critic = stack_trees([self.critic_net.init(k, critic_in) for k in keys])
        log_alpha = jnp.log(hyper["init_alpha"]) if self.stochastic else None
        a_opt, c_opt, al_opt = self._optimisers(hyper)
        env_state = jax.vmap(self.env.reset)(jax.random.split(k_env, self.cfg.num_envs))
        example = self._transition(
            env_state, jnp.zeros((self.cfg.num_envs, self.act_dim)), env_state
        )
        return OffPolicyState(
            actor=actor,
            critic=critic,
            target_critic=critic,
            target_actor=None if self.stochastic else actor,
            log_alpha=log_alpha,
            actor_opt=a_opt.init(actor),
            critic_opt=c_opt.init(critic),
            alpha_opt=al_opt.init(log_alpha) if self.stochastic else None,
            obs_stats=RunningStats.create(self.obs_dim),
            env_state=env_state,
            noise=jax.random.normal(k_noise, (self.cfg.num_envs, self.act_dim)),
            buffer=replay.init(example, self.rows),
            key=key,
            env_steps=jnp.int32(0),
            grad_steps=jnp.int32(0),
        )

    # --- acting ------------------------------------------------------------------------------

    def _normalize(self, stats: RunningStats, obs):
        return stats.normalize(obs) if self.cfg.normalize_obs else obs

    def _mean_action(self, actor, x):
        return jnp.tanh(self.actor_net.apply(actor, x)[..., : self.act_dim])

    def act(self, state: OffPolicyState, obs) -> jax.Array:
        """Deterministic action(s) for raw observations: tanh of the actor's mean."""
        return self._mean_action(
            state.actor, self._normalize(state.obs_stats, policy_input(self.env, obs))
        )

    def sample_act(self, state: OffPolicyState, obs, key, hyper) -> jax.Array:
        """Exploratory action(s) for raw observations: SAC's squashed Gaussian, TD3/DDPG's
        mean action plus their Gaussian exploration noise (the stochastic evaluation's)."""
        x = self._normalize(state.obs_stats, policy_input(self.env, obs))
        noise = jax.random.normal(key, x.shape[:-1] + (self.act_dim,))
        return self._explore(state, x, noise, hyper)

    def _explore(self, state: OffPolicyState, x, noise, hyper):
        """Exploratory actions from standard-normal ``noise`` (SAC: its Gaussian's own draw)."""
        if self.stochastic:
            return self.losses["sample"](state.actor, x, noise)[0]
        action = self._mean_action(state.actor, x)
        return jnp.clip(action + hyper["exploration_noise"] * noise, -1.0, 1.0)

    @staticmethod
    def _next_noise(noise, done, key, rho):
        """AR(1) noise with a standard-normal marginal: ``rho`` > 0 makes exploration persist
        over steps (a base turn of many steps), and a new episode starts from a fresh draw."""
        fresh = jax.random.normal(key, noise.shape)
        walked = rho * noise + jnp.sqrt(1.0 - rho**2) * fresh
        return jnp.where(done[:, None] > 0, fresh, walked)

    # --- collection --------------------------------------------------------------------------

    def _transition(self, env_state, action, next_state) -> dict:
        info = next_state.info
        transition = {
            "obs": env_state.obs,
            "action": action,
            "reward": next_state.reward,
            "next_obs": info["final_obs"],
            "termination": next_state.done * (1.0 - info["truncation"]),
        }
        if self.use_her and "penalty" in next_state.metrics:  # kept beside relabelled rewards
            transition["penalty"] = next_state.metrics["penalty"]
        return transition

    def _collect(self, state: OffPolicyState, hyper):
        """``collect_steps`` batched env steps into the buffer; returns the state and stats."""

        def step(carry, _):
            env_state, noise, buf, key, env_steps = carry
            key, k_noise, k_rand = jax.random.split(key, 3)
            x = self._normalize(state.obs_stats, policy_input(self.env, env_state.obs))
            action = self._explore(state, x, noise, hyper)
            uniform = jax.random.uniform(k_rand, action.shape, minval=-1.0, maxval=1.0)
            action = jnp.where(env_steps < self.cfg.learning_starts, uniform, action)
            next_state = jax.vmap(self.env.step)(env_state, action)
            buf = replay.insert(
                buf, self._transition(env_state, action, next_state), next_state.done
            )
            out = {
                "obs": env_state.obs,
                "done": next_state.done,
                "final": next_state.info["final"],
            }
            noise = self._next_noise(noise, next_state.done, k_noise, hyper["noise_correlation"])
            return (next_state, noise, buf, key, env_steps + self.cfg.num_envs), out

        carry = (state.env_state, state.noise, state.buffer, state.key, state.env_steps)
        (env_state, noise, buf, key, env_steps), traj = jax.lax.scan(
            step, carry, None, length=self.cfg.collect_steps
        )
        state = state.replace(
            env_state=env_state,
            noise=noise,
            buffer=buf,
            key=key,
            env_steps=env_steps,
            obs_stats=self._update_stats(state.obs_stats, traj["obs"]),
        )
        return state, episode_stats(traj["done"], traj["final"])

    def _update_stats(self, stats: RunningStats, obs) -> RunningStats:
        """The observation statistics after a rollout's ``obs`` (with ``her_goal_stats``, also
        the same observations with their achieved goal as the goal, ``her_k`` times over)."""
        if not self.cfg.normalize_obs:
            return stats
        stats = stats.update(policy_input(self.env, obs))
        if self.use_her and self.cfg.her_goal_stats:
            hindsight = {**obs, "desired_goal": obs["achieved_goal"]}
            stats = stats.update(policy_input(self.env, hindsight), weight=self.cfg.her_k)
        return stats

    # --- updates -----------------------------------------------------------------------------

    def _stored_batch(self, state: OffPolicyState, key) -> dict:
        """Raw transitions from the buffer (HER-relabelled for the HER variants)."""
        cfg = self.cfg
        if not self.use_her:
            return replay.sample(state.buffer, key, cfg.batch_size)
        stop = widowx.EARLY_STOP_DISTANCE if self.env.config.termination else None
        return her.sample(
            state.buffer,
            key,
            cfg.batch_size,
            strategy=cfg.her_strategy,
            prob=her.relabel_prob(cfg.her_k),
            max_len=self.env.episode_length,
            compute_reward=self.env.compute_reward,
            stop_distance=stop,
        )

    def _sample(self, state: OffPolicyState, key, hyper) -> dict:
        """A training batch: the stored batch as the networks read it, normalized."""
        batch = self._stored_batch(state, key)
        return {
            "obs": self._normalize(state.obs_stats, policy_input(self.env, batch["obs"])),
            "next_obs": self._normalize(state.obs_stats, policy_input(self.env, batch["next_obs"])),
            "action": batch["action"],
            "reward": batch["reward"] * hyper["reward_scale"],
            "termination": batch["termination"],
        }

    def _critic_step(self, state: OffPolicyState, hyper):
        key, k_batch, k_loss = jax.random.split(state.key, 3)
        batch = self._sample(state, k_batch, hyper)
        target_actor = state.actor if self.stochastic else state.target_actor
        grads, info = jax.grad(self.losses["critic"], has_aux=True)(
            state.critic, state.target_critic, target_actor, state.log_alpha, batch, hyper, k_loss
        )
        updates, critic_opt = self._optimisers(hyper)[1].update(grads, state.critic_opt)
        critic = optax.apply_updates(state.critic, updates)
        state = state.replace(
            critic=critic, critic_opt=critic_opt, key=key, grad_steps=state.grad_steps + 1
        )
        return state, (batch, info)

    def _actor_step(self, state: OffPolicyState, batch, hyper):
        """Actor (and temperature) step, then the target networks' Polyak update."""
        key, k_loss = jax.random.split(state.key)
        a_opt, _, al_opt = self._optimisers(hyper)
        grads, info = jax.grad(self.losses["actor"], has_aux=True)(
            state.actor, state.critic, state.log_alpha, batch, hyper, k_loss
        )
        updates, actor_opt = a_opt.update(grads, state.actor_opt)
        actor = optax.apply_updates(state.actor, updates)
        log_alpha, alpha_opt = state.log_alpha, state.alpha_opt
        if self.stochastic:
            g, alpha_info = jax.grad(self.losses["alpha"], has_aux=True)(log_alpha, info["entropy"])
            updates, alpha_opt = al_opt.update(g, alpha_opt)
            log_alpha = optax.apply_updates(log_alpha, updates)
            info = {**info, **alpha_info}
        target_critic = polyak(state.target_critic, state.critic, hyper["tau"])
        target_actor = None if self.stochastic else polyak(state.target_actor, actor, hyper["tau"])
        state = state.replace(
            actor=actor,
            actor_opt=actor_opt,
            log_alpha=log_alpha,
            alpha_opt=alpha_opt,
            target_critic=target_critic,
            target_actor=target_actor,
            key=key,
        )
        return state, info

    def _updates(self, state: OffPolicyState, hyper):
        """``grad_steps`` critic steps; every ``policy_delay``-th is followed by an actor step.
        Returns the state and the steps' mean metrics.

        The groups of steps run in a while loop whose trip count XLA cannot fold. A loop known
        to run once is removed, and then (one row, one gradient step: DDPG, SAC) XLA fused the
        collection's in-place buffer write into the batch draws, which copies a whole buffer
        field at every iteration: one SAC seed at 500k transitions ran 3x slower, DDPG 5x
        (``bench/offpolicy_parts.py --family mjx --buffer-size 500000 --rows 1``)."""
        delay = self.cfg.policy_delay
        groups = self.cfg.grad_steps // delay

        def group(state):
            state, (batch, c_info) = jax.lax.scan(
                lambda s, _: self._critic_step(s, hyper), state, None, length=delay
            )
            last = jax.tree.map(lambda x: x[-1], batch)
            state, a_info = self._actor_step(state, last, hyper)
            return state, {**jax.tree.map(jnp.mean, c_info), **a_info}

        def body(carry):
            done, state, total = carry
            state, info = group(state)
            return done + 1, state, jax.tree.map(jnp.add, total, info)

        zeros = jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), jax.eval_shape(group, state)[1])
        trips = jax.lax.optimization_barrier(jnp.int32(groups))  # a count XLA cannot fold
        _, state, total = jax.lax.while_loop(lambda c: c[0] < trips, body, (0, state, zeros))
        return state, jax.tree.map(lambda x: x / groups, total)

    def _iteration(self, state: OffPolicyState, hyper):
        state, stats = self._collect(state, hyper)
        ready = state.env_steps >= self.cfg.learning_starts
        updated, info = self._updates(state, hyper)
        keep = (
            "actor",
            "critic",
            "target_critic",
            "target_actor",
            "log_alpha",
            "actor_opt",
            "critic_opt",
            "alpha_opt",
            "grad_steps",
        )
        merged = {
            k: jax.tree.map(
                lambda n, o: jnp.where(ready, n, o), getattr(updated, k), getattr(state, k)
            )
            for k in keep
        }
        state = state.replace(key=updated.key, **merged)
        return state, {**info, **stats}

    def chunk(self, state: OffPolicyState, hyper):
        """``iterations_per_chunk`` collect-and-update iterations in one ``lax.scan``."""
        state, metrics = jax.lax.scan(
            lambda s, _: self._iteration(s, hyper),
            state,
            None,
            length=self.cfg.iterations_per_chunk,
        )
        out = summarise_chunk(metrics)
        out["grad_steps"] = state.grad_steps.astype(jnp.float32)
        return state, out

    def export(self, state: OffPolicyState) -> PolicyExport:
        """The actor's mean path (SAC: the first ``action_size`` outputs) with a tanh squash."""
        layers = [(np.asarray(w), np.asarray(b)) for w, b in mlp_layers(state.actor)]
        w, b = layers[-1]
        layers[-1] = (w[:, : self.act_dim], b[: self.act_dim])
        stats = state.obs_stats
        return PolicyExport(
            layers,
            np.asarray(stats.mean),
            np.asarray(stats.var),
            self.cfg.normalize_obs,
            self.cfg.activation,
            "tanh",
        )


class SAC(OffPolicy):
    name, Config, stochastic = "sac", SACConfig, True


class TD3(OffPolicy):
    name, Config = "td3", TD3Config


class DDPG(OffPolicy):
    name, Config = "ddpg", DDPGConfig


class SACHER(SAC):
    name, Config, use_her = "sac_her", SACHERConfig, True


class TD3HER(TD3):
    name, Config, use_her = "td3_her", TD3HERConfig, True
