"""Recurrent PPO in the batched simulator, in the shape of PureJaxRL's ``ppo_rnn.py``.

``make_train(settings, data)`` returns a pure ``train(key)``: one ``jax.jit`` runs the whole
training and ``jax.vmap(train)(keys)`` runs seeds side by side. The pieces are exposed for a
host loop that checkpoints between chunks (:mod:`jaxnav.training.ppo_adapter`): ``init(key) ->
Runner`` and ``run_updates(runner, n) -> (Runner, metrics)``.

One update: ``num_steps`` steps of ``num_envs`` agents (:mod:`jaxnav.sim.gymnax_env`,
auto-resetting), the LSTM carry put back to the path-start carry where an episode starts;
GAE; ``update_epochs`` passes of ``num_minibatches`` minibatches (split over environments,
whole sequences, replayed from the carry saved at the segment's start); clipped policy
objective, clipped value loss, entropy bonus, and an optional fading behaviour-cloning term
(-log of the probability of the distance field's optimal legal moves: a privileged label, loss only).

Actor: any model of :mod:`jaxnav.agents.networks` (``step_network``; the deployed policy keeps its
parameter count). Critic: a separate small MLP (``params["critic"]``) on the scaled
observation and the actor's hidden state (gradient stopped), so it can read the memory but
never trains the actor.

Devices: the update runs under ``shard_map`` over a 1-D mesh of ``num_devices`` local devices,
the environments split between them; gradients (and the advantage statistics) are averaged
with ``pmean``, so the parameters stay identical on every device and equal (to float
rounding) to one device on the same batch. Once ``jax.distributed`` has started (:mod:`jaxnav.sim.distributed`)
the mesh spans every process's devices, so the same program (and its Orbax checkpoints) runs across
processes or machines, each holding its share of the environments.

Speed only (``benchmarks/ppo.py --variant``): ``critic_hidden`` (the critic's width), ``critic_dtype``
(``bfloat16`` critic matmuls) and ``unroll`` (the rollout's ``lax.scan`` unroll, and the replay's for the
kinds without the fused LSTM path).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from jaxnav.agents.config import ModelConfig, feature_size, has_memory, is_planner, layer_plan, scale_obs, scaled_size
from jaxnav.agents.lstm import lstm_scan, packed_lstm
from jaxnav.agents.networks import (
    carried_features,
    init_carry_for,
    init_params,
    net_carry_for,
    network_input,
    step_network,
)
from jaxnav.errors import ConfigError
from jaxnav.sim.gymnax_env import (
    REWARD_DEFAULTS,
    REWARD_OPTIONS,
    EnvParams,
    RewardSettings,
    draw_problem,
    expert_moves,
    observe_episode,
    reward_error,
    start_episode,
    step_episode,
)
from jaxnav.sim.policy import restart_where
from jaxnav.sim.rules import Protocol, mask_logits
from jaxnav.sim.sensing import OBS_SIZE
from jaxnav.training import optim

AXIS = "envs"


@dataclasses.dataclass(frozen=True)
class PPOSettings:
    """Static PPO settings (hashable)."""

    num_envs: int = 2048
    num_steps: int = 64  # rollout length per update
    num_updates: int = 200
    update_epochs: int = 2
    num_minibatches: int = 4
    learning_rate: float = 3e-3
    anneal_lr: bool = True
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_eps: float = 0.2
    ent_coef: float = 0.003
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    critic_hidden: int = 16  # measured: learns as well as 64 in the same wall time and 1.6x the speed (README)
    critic_dtype: str = "float32"  # or "bfloat16": the critic's matmuls (measured in benchmarks/README.md)
    unroll: int = 1  # lax.scan unroll of the rollout and of the replay (speed only)
    bc_coef: float = 0.0  # weight of the behaviour-cloning term at update 0
    bc_updates: int = 0  # it fades linearly to 0 over this many updates
    curriculum_updates: int = 0  # > 0: the longest drawn path grows from curriculum_start to max over these
    curriculum_start: float = 20.0
    max_distance: float = 1e9  # problems longer than this are never drawn
    num_devices: int = 1  # local devices per process; 0: as many as there are that split num_envs evenly
    # the environment's reward settings (sim.gymnax_env.RewardSettings: the same defaults and the same rule as make's)
    goal_reward: float = REWARD_DEFAULTS["goal_reward"]
    step_cost: float = REWARD_DEFAULTS["step_cost"]
    shaping: float = REWARD_DEFAULTS["shaping"]
    shaping_gamma: float = REWARD_DEFAULTS["shaping_gamma"]  # 1 = phi(s') - phi(s) (see RewardSettings)
    revisit_penalty: float = REWARD_DEFAULTS["revisit_penalty"]
    revisit_window: int = REWARD_DEFAULTS["revisit_window"]

    def validate(self) -> PPOSettings:
        """Raise ConfigError naming the first bad field."""
        checks = [("num_envs", self.num_envs >= 1), ("num_steps", self.num_steps >= 1),
                  ("num_updates", self.num_updates >= 1), ("update_epochs", self.update_epochs >= 1),
                  ("num_minibatches", self.num_minibatches >= 1), ("learning_rate", self.learning_rate > 0),
                  ("gamma", 0 < self.gamma <= 1), ("gae_lambda", 0 <= self.gae_lambda <= 1),
                  ("clip_eps", self.clip_eps > 0), ("num_devices", self.num_devices >= 0),
                  ("critic_hidden", self.critic_hidden >= 1),
                  ("critic_dtype", self.critic_dtype in ("float32", "bfloat16")), ("unroll", self.unroll >= 1),
                  ("ent_coef", self.ent_coef >= 0), ("vf_coef", self.vf_coef >= 0),
                  ("max_grad_norm", self.max_grad_norm > 0), ("bc_coef", self.bc_coef >= 0),
                  ("bc_updates", self.bc_updates >= 0), ("curriculum_updates", self.curriculum_updates >= 0),
                  ("curriculum_start", self.curriculum_start > 0), ("max_distance", self.max_distance > 0)]
        for name, ok in checks:
            if not ok:
                raise ConfigError(f"ppo.{name} = {getattr(self, name)!r}: out of range")
        message = reward_error({key: getattr(self, key) for key in REWARD_OPTIONS})  # make's rule
        if message is not None:
            raise ConfigError(f"ppo.{message}")
        if self.num_envs % (max(self.num_devices, 1) * self.num_minibatches):
            raise ConfigError(f"ppo.num_envs = {self.num_envs}: must split evenly into num_devices x num_minibatches "
                              f"({self.num_devices} x {self.num_minibatches})")
        return self

    @property
    def rewards(self) -> RewardSettings:
        """The reward settings of the environment."""
        return RewardSettings.from_options({key: getattr(self, key) for key in REWARD_OPTIONS})


class Runner(NamedTuple):
    """Everything a training run carries between updates (all arrays: checkpointed whole)."""

    params: Any  # {"actor": model params, "critic": critic params}
    opt_state: Any
    agents: Any  # sim.gymnax_env.NavState[N]
    carry: Any  # the actor's carry, leaves f32[N, hidden]
    key: Any  # u32[2]
    update: Any  # i32[]: updates done


class Transition(NamedTuple):
    """One rollout step of every agent (a leading T axis in the trajectory)."""

    obs: Any  # f32[N, 11 + F]: the raw observation, then a carried state's features (F = feature_size; 0 without)
    legal: Any  # bool[N, 8]
    reset: Any  # bool[N]: the carry was reset before this step
    action: Any  # i32[N]
    logp: Any  # f32[N]
    value: Any  # f32[N]
    reward: Any  # f32[N]
    done: Any  # bool[N]
    expert: Any  # bool[N, 8]: the optimal legal moves (all False when behaviour cloning is off)


class Metrics(NamedTuple):
    """Per update (a leading axis over updates from the scan)."""

    episodes: Any  # f32[]
    success_rate: Any  # f32[]: among episodes finished in the update
    episode_return: Any
    episode_length: Any  # steps
    loss: Any
    pg_loss: Any
    value_loss: Any
    entropy: Any
    approx_kl: Any
    clip_frac: Any
    bc_loss: Any
    max_distance: Any


# ---------------------------------------------------------------------------- critic


def init_critic(key, features: int, width: int):
    """The critic MLP's parameters: ``features`` (inputs + hidden size) -> ``width`` -> ``width`` -> 1."""
    sizes = [features, width, width, 1]
    params = {}
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        scale = 1.0 if i == len(sizes) - 2 else np.sqrt(2.0)
        w = jax.nn.initializers.orthogonal(scale)(jax.random.fold_in(key, i), (a, b), jnp.float32)
        params[f"dense_{i}"] = {"kernel": w, "bias": jnp.zeros((b,), jnp.float32)}
    return params


def critic_value(params, x, dtype: str = "float32"):
    """f32[...]: the critic's value of features ``x`` f32[..., inputs + hidden], its layers computed in ``dtype``
    (``bfloat16``: inputs and weights cast down, the value cast back to f32; the parameters stay f32)."""
    n = len(params)
    lead = x.shape[:-1]
    x = x.reshape(-1, x.shape[-1]).astype(dtype)  # 2-D matmuls: XLA's CPU dots (and their gradients) are faster
    for i in range(n):
        x = x @ params[f"dense_{i}"]["kernel"].astype(dtype) + params[f"dense_{i}"]["bias"].astype(dtype)
        if i < n - 1:
            x = jnp.tanh(x)
    return x[:, 0].astype(jnp.float32).reshape(lead)


def critic_inputs(model: ModelConfig) -> int:
    """The critic's input width: the model's scaled inputs (11 + extra), a planner kind's 8 field features (not a
    memory agent's crop, which the actor's hidden state summarises) and its hidden size."""
    field = feature_size(model) if is_planner(model) else 0
    return (scaled_size(model) if model.scale_inputs else 11) + field + model.hidden


def _net_hidden(model: ModelConfig, net, obs):
    """f32[..., hidden]: the last recurrent layer's hidden state of a network carry ``net`` (LSTM ``(c, h)`` -> ``h``;
    GRU ``h``); zeros for a memoryless network."""
    if not net:
        return jnp.zeros(obs.shape[:-1] + (model.hidden,), jnp.float32)
    last = net[-1]
    return last[1] if isinstance(last, tuple) else last


def _hidden(model: ModelConfig, carry, obs):
    """f32[..., hidden]: :func:`_net_hidden` of the network part of ``carry`` (a memory or planner kind's
    ``carry[1]``)."""
    return _net_hidden(model, carry[1] if has_memory(model) else carry, obs)


def _features_h(model: ModelConfig, obs, h):
    """f32[..., critic_inputs]: the critic's input: the scaled observation (``obs`` f32[..., 11 + F], the rollout's),
    a planner kind's field features, the actor's hidden state (no grad)."""
    parts = [scale_obs(model, obs[..., :OBS_SIZE])]
    if is_planner(model):
        parts.append(obs[..., OBS_SIZE:OBS_SIZE + feature_size(model)])
    return jnp.concatenate(parts + [jax.lax.stop_gradient(h)], axis=-1)


def _reset_carry(model: ModelConfig, carry, reset):
    """The carry with rows where ``reset`` (bool[N]) put back to the path-start carry."""
    return restart_where(reset, init_carry_for(model), carry)


def sense(model: ModelConfig, carry, obs):
    """``(carry, obs f32[N, 11 + F])``: a kind with a carried state senses the raw ``obs`` f32[N, 11] into it and its
    features are appended to the observation (:func:`jaxnav.agents.networks.carried_features`); other kinds: as given.
    The rollout stores what this returns, so the replay never runs the window or the memory again."""
    if not has_memory(model):
        return carry, obs
    state, features = jax.vmap(functools.partial(carried_features, model))(carry[0], obs)
    return (state, carry[1]), jnp.concatenate([obs, features], axis=-1)


def batch_carry(model: ModelConfig, n: int):
    """The path-start carry of ``n`` agents."""
    return jax.tree_util.tree_map(lambda c: jnp.broadcast_to(c, (n,) + c.shape), init_carry_for(model))


# ---------------------------------------------------------------------------- GAE


def gae(reward, value, done, last_value, gamma: float, lam: float):
    """``(advantages, targets)`` f32[T, N] of a trajectory (``done`` bool[T, N]: the episode ended at t)."""
    def body(carry, x):
        adv_next, value_next = carry
        r, v, d = x
        nonterminal = 1.0 - d.astype(jnp.float32)
        delta = r + gamma * value_next * nonterminal - v
        adv = delta + gamma * lam * nonterminal * adv_next
        return (adv, v), adv

    _, adv = jax.lax.scan(body, (jnp.zeros_like(last_value), last_value), (reward, value, done), reverse=True)
    return adv, adv + value


# ---------------------------------------------------------------------------- loss and update


def _fusable(model: ModelConfig) -> bool:
    """Whether the replay can take the fused LSTM path: one LSTM layer and the head (the paper's ``lstm``), or a
    ``planner-lstm`` (the same, then its prior on the given features)."""
    return model.kind in ("lstm", "planner-lstm")


def _actor_scan(model: ModelConfig, actor, carry0, obs, reset, fused: bool | None = None, unroll: int = 1):
    """``(logits f32[T, N, 8], pre-step hidden f32[T, N, hidden])`` of the actor along a segment from ``carry0``.

    ``obs``: f32[T, N, 11 + F], the rollout's (a carried state's features appended, :func:`sense`): the network
    alone is replayed (:func:`jaxnav.agents.networks.step_network`), from the network part of ``carry0``.
    The paper's single-layer LSTM (and the planner LSTM) takes a fused path (the input projection of every step as
    one matmul before the scan, as :func:`jaxnav.agents.networks.sequence_logits`); other kinds step the network.
    Tested equal to stepping the policy.
    """
    if fused is None:
        fused = _fusable(model)
    net0 = carry0[1] if has_memory(model) else carry0
    if fused:
        w_in, w_h, bias = packed_lstm(actor["lstm_0"])
        t, n = obs.shape[:2]
        x = network_input(model, obs).reshape(t * n, -1)  # 2-D matmuls here and below: faster on XLA's CPU
        z_in = (x @ w_in + bias).reshape(t, n, -1)  # f32[T, N, 4H]
        ((c0, h0),) = net0
        h_pre, h_post = lstm_scan(z_in, w_h, c0, h0, reset, model.hidden)  # hand-written backward
        logits = h_post.reshape(t * n, -1) @ actor["head"]["kernel"] + actor["head"]["bias"]
        for layer in layer_plan(model):  # the planner's prior, as _plan_step applies it: logits - gain * features
            if layer.kind == "prior":
                logits = logits - actor[layer.name] * x[:, -layer.width:]
        return logits.reshape(t, n, -1), h_pre
    start = net_carry_for(model)

    def body(net, x):
        o, r = x
        net = restart_where(r, start, net)
        h = _net_hidden(model, net, o)
        net, logits = jax.vmap(functools.partial(step_network, model, actor))(net, o)
        return net, (logits, h)

    _, (logits, h_pre) = jax.lax.scan(body, net0, (obs, reset), unroll=unroll)
    return logits, h_pre


def sequence_outputs(model: ModelConfig, params, carry0, obs, reset, critic_dtype: str = "float32", unroll: int = 1):
    """``(logits f32[T, N, 8], value f32[T, N])`` replayed along a segment from ``carry0``."""
    logits, h_pre = _actor_scan(model, params["actor"], carry0, obs, reset, unroll=unroll)
    return logits, critic_value(params["critic"], _features_h(model, obs, h_pre), critic_dtype)


class Batch(NamedTuple):
    """A minibatch: whole segments of some environments (T steps, B envs)."""

    carry0: Any  # the actor carry at the segment start, leaves f32[B, hidden]
    traj: Transition  # leaves [T, B, ...]
    advantages: Any  # f32[T, B]
    targets: Any  # f32[T, B]


def _pmean(x, axis):
    return jax.lax.pmean(x, axis) if axis else x


def ppo_loss(model: ModelConfig, s: PPOSettings, params, batch: Batch, bc_weight, axis=None):
    """The PPO loss of a minibatch (means over its steps); aux: (pg, value, entropy, kl, clip_frac, bc)."""
    t = batch.traj
    logits, value = sequence_outputs(model, params, batch.carry0, t.obs, t.reset, s.critic_dtype, s.unroll)
    logp_all = jax.nn.log_softmax(mask_logits(logits, t.legal), axis=-1)
    logp = jnp.take_along_axis(logp_all, t.action[..., None], axis=-1)[..., 0]
    adv = batch.advantages
    mean = _pmean(jnp.mean(adv), axis)
    var = _pmean(jnp.mean(jnp.square(adv - mean)), axis)
    adv = (adv - mean) / (jnp.sqrt(var) + 1e-8)
    log_ratio = logp - t.logp
    ratio = jnp.exp(log_ratio)
    pg = -jnp.mean(jnp.minimum(ratio * adv, jnp.clip(ratio, 1 - s.clip_eps, 1 + s.clip_eps) * adv))
    v_clipped = t.value + jnp.clip(value - t.value, -s.clip_eps, s.clip_eps)
    v_loss = 0.5 * jnp.mean(jnp.maximum(jnp.square(value - batch.targets), jnp.square(v_clipped - batch.targets)))
    entropy = jnp.mean(-jnp.sum(jnp.exp(logp_all) * logp_all, axis=-1))
    kl = jnp.mean((ratio - 1) - log_ratio)
    clip_frac = jnp.mean((jnp.abs(ratio - 1) > s.clip_eps).astype(jnp.float32))
    if s.bc_coef > 0:
        has_label = jnp.any(t.expert, axis=-1)
        label = t.expert | ~has_label[..., None]  # unlabelled steps (masked out below) keep a finite value
        bc_steps = -jax.nn.logsumexp(jnp.where(label, logp_all, -jnp.inf), axis=-1)  # -log P(an optimal move)
        bc = jnp.sum(jnp.where(has_label, bc_steps, 0.0)) / jnp.maximum(jnp.sum(has_label), 1.0)
    else:  # no labels were gathered (the rollout skips them): no term
        bc = jnp.zeros((), jnp.float32)
    loss = pg + s.vf_coef * v_loss - s.ent_coef * entropy + bc_weight * bc
    return loss, (pg, v_loss, entropy, kl, clip_frac, bc)


def optimizer_spec(s: PPOSettings) -> optim.OptimizerSpec:
    """Gradient clipping (``max_grad_norm``) then Adam with eps 1e-5, the learning rate annealed linearly to 0 over
    all minibatch steps (``anneal_lr``; else constant)."""
    steps = s.num_updates * s.update_epochs * s.num_minibatches
    return optim.OptimizerSpec("adam", s.learning_rate, "linear" if s.anneal_lr else "constant", steps, eps=1e-5,
                               clip_norm=s.max_grad_norm)


def ppo_update(model: ModelConfig, s: PPOSettings, optimizer, params, opt_state, carry0, traj: Transition,
               advantages, targets, key, bc_weight, axis=None):
    """``update_epochs`` passes over ``num_minibatches`` env-minibatches; the gradient mean over ``axis``.

    Returns ``(params, opt_state, losses)``, losses a tuple of f32[] means over the minibatch steps.
    """
    n = advantages.shape[1]

    def minibatch_step(state, batch):
        params, opt_state = state
        grad_fn = jax.grad(functools.partial(ppo_loss, model, s), has_aux=True)
        grads, aux = grad_fn(params, batch, bc_weight, axis)
        grads = _pmean(grads, axis)
        loss = ppo_loss_total(s, aux, bc_weight)
        updates, opt_state = optimizer.update(grads, opt_state, params)
        return (optax.apply_updates(params, updates), opt_state), (loss, *aux)

    def epoch(state, epoch_key):
        order = jax.random.permutation(epoch_key, n)
        k = s.num_minibatches

        def split(x, axis_index):  # [.., N, ..] -> [k, .., N / k, ..] along the env axis
            x = jnp.take(x, order, axis=axis_index)
            x = x.reshape(x.shape[:axis_index] + (k, n // k) + x.shape[axis_index + 1:])
            return jnp.moveaxis(x, axis_index, 0)

        batches = Batch(carry0=jax.tree_util.tree_map(lambda x: split(x, 0), carry0),
                        traj=jax.tree_util.tree_map(lambda x: split(x, 1), traj),
                        advantages=split(advantages, 1), targets=split(targets, 1))
        return jax.lax.scan(minibatch_step, state, batches)

    (params, opt_state), losses = jax.lax.scan(epoch, (params, opt_state), jax.random.split(key, s.update_epochs))
    return params, opt_state, tuple(_pmean(jnp.mean(x), axis) for x in losses)


def ppo_loss_total(s: PPOSettings, aux, bc_weight):
    """f32[]: the total loss from its parts (for the metrics)."""
    pg, v_loss, entropy, _, _, bc = aux
    return pg + s.vf_coef * v_loss - s.ent_coef * entropy + bc_weight * bc


# ---------------------------------------------------------------------------- rollout


def schedule(s: PPOSettings, update, longest: float = 1e4):
    """``(max_distance f32[], bc_weight f32[])`` at update ``update`` (the curriculum, growing linearly to
    ``longest``, the pool's longest problem, and the BC fade)."""
    u = update.astype(jnp.float32)
    if s.curriculum_updates > 0:
        frac = jnp.clip(u / s.curriculum_updates, 0.0, 1.0)
        top = min(s.max_distance, longest)
        limit = s.curriculum_start + frac * (top - s.curriculum_start)
        limit = jnp.where(frac >= 1.0, jnp.float32(s.max_distance), limit)
    else:
        limit = jnp.float32(s.max_distance)
    if s.bc_updates > 0:
        bc = s.bc_coef * jnp.clip(1.0 - u / s.bc_updates, 0.0, 1.0)
    else:
        bc = jnp.float32(s.bc_coef)
    return jnp.asarray(limit, jnp.float32), jnp.asarray(bc, jnp.float32)


def policy_step(model: ModelConfig, params, carry, obs, legal, key):
    """One sampling step of a batch: ``(carry, action i32[N], logp f32[N], pre-step hidden f32[N, hidden],
    obs f32[N, 11 + F])`` from the raw ``obs`` f32[N, 11]; the last output is the network's observation
    (:func:`sense`: a carried state's features appended), which the rollout stores for the replay."""
    h = _hidden(model, carry, obs)
    carry, obs = sense(model, carry, obs)
    step = functools.partial(step_network, model, params["actor"])
    if has_memory(model):
        net, logits = jax.vmap(step)(carry[1], obs)
        carry = (carry[0], net)
    else:
        carry, logits = jax.vmap(step)(carry, obs)
    logits = mask_logits(logits, legal)
    action = jax.random.categorical(key, logits).astype(jnp.int32)
    logp = jnp.take_along_axis(jax.nn.log_softmax(logits), action[:, None], axis=-1)[:, 0]
    return carry, action, logp, h, obs


def bootstrap_features(model: ModelConfig, carry, obs):
    """f32[N, critic_inputs]: the critic's input at the observation ``obs`` f32[N, 11] after a segment (the carried
    state senses it, as the next step will; the sensed state itself is dropped)."""
    _, obs_in = sense(model, carry, obs)
    return _features_h(model, obs_in, _hidden(model, carry, obs))


def rollout(model: ModelConfig, s: PPOSettings, protocol: Protocol, data: EnvParams, params, agents, carry,
            key, max_distance, reset0):
    """``num_steps`` steps of the local agents: ``(agents, carry, reset, Transition[T], StepInfo[T])``."""
    rewards = s.rewards
    with_expert = s.bc_coef > 0

    def body(state, step_key):
        agents, carry, reset = state
        key_act, key_env = jax.random.split(step_key)
        obs, legal = jax.vmap(functools.partial(observe_episode, data, protocol))(agents)
        carry_new, action, logp, h, obs_in = policy_step(model, params, carry, obs, legal, key_act)
        expert = (jax.vmap(functools.partial(expert_moves, data))(agents, legal) if with_expert
                  else jnp.zeros_like(legal))
        env_keys = jax.random.split(key_env, action.shape[0])
        agents, info = jax.vmap(functools.partial(step_episode, data, protocol, rewards),
                                in_axes=(0, 0, 0, 0, None))(agents, action, legal, env_keys, max_distance)
        carry_new = _reset_carry(model, carry_new, info.done)
        tr = Transition(obs_in, legal, reset, action, logp, h, info.reward, info.done, expert)
        return (agents, carry_new, info.done), (tr, info)

    (agents, carry, reset), (traj, infos) = jax.lax.scan(body, (agents, carry, reset0),
                                                         jax.random.split(key, s.num_steps), unroll=s.unroll)
    value = critic_value(params["critic"], _features_h(model, traj.obs, traj.value), s.critic_dtype)  # one batch
    return agents, carry, reset, traj._replace(value=value), infos


def _episode_metrics(infos, axis):
    done = infos.done.astype(jnp.float32)
    total = lambda x: jax.lax.psum(jnp.sum(x), axis) if axis else jnp.sum(x)  # noqa: E731
    episodes = total(done)
    denom = jnp.maximum(episodes, 1.0)
    return (episodes, total(done * infos.success) / denom, total(done * infos.ret) / denom,
            total(done * infos.steps) / denom)


# ---------------------------------------------------------------------------- one update, the train program


class Program(NamedTuple):
    """The pieces of a training program (all pure; jit them at the edge)."""

    init: Any  # key u32[2] -> Runner
    update: Any  # Runner -> (Runner, Metrics)
    train: Any  # key -> (Runner, Metrics[num_updates])
    shardings: Any  # Runner of NamedSharding: the environments split over the mesh, the rest replicated


def make_mesh(num_devices: int) -> Mesh:
    """A 1-D mesh over the first ``num_devices`` local devices of every process (one process: of this one),
    process 0's first: with ``jax.distributed`` started, the one program spans every process."""
    devices = jax.local_devices()
    if num_devices > len(devices):
        raise ConfigError(f"ppo.num_devices = {num_devices}: only {len(devices)} local devices "
                          f"(XLA_FLAGS=--xla_force_host_platform_device_count=N splits a CPU)")
    per_process: dict[int, list] = {}  # one process: its local devices, in order
    for d in jax.devices():
        per_process.setdefault(d.process_index, []).append(d)
    return Mesh(np.asarray([d for i in sorted(per_process) for d in per_process[i][:num_devices]]), (AXIS,))


def device_count(s: PPOSettings) -> int:
    """The local devices a process uses: ``num_devices``, or with 0 the most of ``jax.local_devices()`` that split
    ``num_envs`` evenly (with ``num_minibatches``, over every process)."""
    if s.num_devices > 0:
        return s.num_devices
    total = s.num_minibatches * jax.process_count()
    fits = [d for d in range(1, len(jax.local_devices()) + 1) if s.num_envs % (d * total) == 0]
    return max(fits) if fits else 1


def runner_shardings(mesh: Mesh) -> Runner:
    """Where a :class:`Runner` lives on ``mesh``: agents and carry split along the environments, the rest
    replicated (a prefix tree for ``jax.jit(..., out_shardings=)``)."""
    rep, env = NamedSharding(mesh, P()), NamedSharding(mesh, P(AXIS))
    return Runner(params=rep, opt_state=rep, agents=env, carry=env, key=rep, update=rep)


def make_train(model: ModelConfig, s: PPOSettings, protocol: Protocol, data: EnvParams, init_actor=None) -> Program:
    """The pure training program of ``model`` under ``s`` on ``data``; ``init_actor``: start parameters (else fresh).

    The mesh is :func:`make_mesh`: ``num_devices`` local devices, of every process once ``jax.distributed``
    has started (``num_envs`` then split over all of them); jit ``init`` with ``out_shardings=shardings``.
    """
    s.validate()
    optimizer = optim.make_optimizer(optimizer_spec(s))
    mesh = make_mesh(device_count(s))
    if s.num_envs % (mesh.size * s.num_minibatches):
        raise ConfigError(f"ppo.num_envs = {s.num_envs}: must split evenly into the {mesh.size} devices of "
                          f"{jax.process_count()} process(es) x num_minibatches ({s.num_minibatches})")
    with_axis = AXIS
    longest = float(np.max(np.asarray(data.pool.distance)))

    def init(key) -> Runner:
        key_actor, key_critic, key_env, key_run = jax.random.split(key, 4)
        actor = init_params(model, key_actor) if init_actor is None else init_actor
        params = {"actor": actor, "critic": init_critic(key_critic, critic_inputs(model), s.critic_hidden)}
        limit, _ = schedule(s, jnp.zeros((), jnp.int32), longest)
        index = jax.vmap(draw_problem, in_axes=(None, 0, None))(data.pool, jax.random.split(key_env, s.num_envs), limit)
        agents = jax.vmap(functools.partial(start_episode, data, protocol, s.rewards))(index)
        return Runner(params, optimizer.init(params), agents, batch_carry(model, s.num_envs), key_run,
                      jnp.zeros((), jnp.int32))

    def local_update(params, opt_state, agents, carry, key, update):
        key = jax.random.fold_in(key, jax.lax.axis_index(with_axis))
        key_roll, key_update = jax.random.split(jax.random.fold_in(key, update))
        limit, bc_weight = schedule(s, update, longest)
        carry0 = carry
        reset0 = jnp.zeros(agents.slot.shape, bool)
        agents, carry, _, traj, infos = rollout(model, s, protocol, data, params, agents, carry, key_roll, limit,
                                                reset0)
        obs, _ = jax.vmap(functools.partial(observe_episode, data, protocol))(agents)
        last_value = critic_value(params["critic"], bootstrap_features(model, carry, obs), s.critic_dtype)
        advantages, targets = gae(traj.reward, traj.value, traj.done, last_value, s.gamma, s.gae_lambda)
        params, opt_state, losses = ppo_update(model, s, optimizer, params, opt_state, carry0, traj, advantages,
                                               targets, key_update, bc_weight, with_axis)
        episodes = _episode_metrics(infos, with_axis)
        loss, pg, v_loss, entropy, kl, clip_frac, bc = losses
        metrics = Metrics(*episodes, loss, pg, v_loss, entropy, kl, clip_frac, bc, limit)
        return params, opt_state, agents, carry, metrics

    sharded = jax.shard_map(local_update, mesh=mesh, in_specs=(P(), P(), P(AXIS), P(AXIS), P(), P()),
                            out_specs=(P(), P(), P(AXIS), P(AXIS), P()), check_vma=False)

    def update(runner: Runner):
        params, opt_state, agents, carry, metrics = sharded(runner.params, runner.opt_state, runner.agents,
                                                            runner.carry, runner.key, runner.update)
        return Runner(params, opt_state, agents, carry, runner.key, runner.update + 1), metrics

    def train(key):
        return jax.lax.scan(lambda r, _: update(r), init(key), None, length=s.num_updates)

    return Program(init=init, update=update, train=train, shardings=runner_shardings(mesh))


def run_updates(program: Program, runner: Runner, n: int):
    """``n`` updates as one scan: ``(runner, Metrics[n])`` (jit with ``n`` static)."""
    return jax.lax.scan(lambda r, _: program.update(r), runner, None, length=n)


def make_sharded_update(model: ModelConfig, s: PPOSettings, num_devices: int):
    """A jitted ``(params, opt_state, carry0, traj, advantages, targets, key) -> (params, opt_state, losses)``
    over ``num_devices`` local devices (envs split, gradient mean): the data-parallel update alone, for tests."""
    optimizer = optim.make_optimizer(optimizer_spec(s))
    mesh = make_mesh(num_devices)
    fn = functools.partial(ppo_update, model, s, optimizer, axis=AXIS)

    def local(params, opt_state, carry0, traj, advantages, targets, key):
        return fn(params, opt_state, carry0, traj, advantages, targets, key, jnp.float32(s.bc_coef))

    env1 = P(None, AXIS)
    return jax.jit(jax.shard_map(local, mesh=mesh, in_specs=(P(), P(), P(AXIS), env1, env1, env1, P()),
                                 out_specs=(P(), P(), P()), check_vma=False)), optimizer
