"""A PureJaxRL-shaped recurrent PPO (``purejaxrl/ppo_rnn.py``'s structure), written against gymnax's interface only.

It knows nothing of jaxnav: the environment comes from ONE call, ``env, env_params = make_env()`` (PureJaxRL has
``gymnax.make(config["ENV_NAME"])`` there), and is wrapped in gymnax's own ``FlattenObservationWrapper`` and
``LogWrapper`` exactly as ``ppo_rnn.py`` does. The rest is the usual shape: a GRU ``ScannedRNN`` actor-critic in
Flax linen, ``make_train(config, make_env)`` returning a jittable ``train(rng)``, ``jax.vmap(env.reset, in_axes=(0,
None))`` and ``jax.vmap(env.step, in_axes=(0, 0, 0, None))``, GAE, ``UPDATE_EPOCHS`` epochs of ``NUM_MINIBATCHES``
minibatches (whole environments, the recurrent state from the rollout's start) with optax, and the metrics are the
rollouts' ``info`` (``returned_episode_returns``, ``returned_episode`` ... from the LogWrapper), f[U, T, N].

gymnax 1.1's ``step`` returns ``(obs, state, reward, terminated, truncated, info)``; as in PureJaxRL an episode's end
(``terminated | truncated``) stops the bootstrap and resets the recurrent state; no action mask (an illegal move is
just an action). Distrax is replaced by the few lines of a categorical it needs.

``PYTHONPATH=. python tests/purejaxrl_ppo.py`` trains on a small jaxnav map (16 envs x 64 steps x 40 updates) and prints
the logged mean episode return per update.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax.linen.initializers import constant, orthogonal
from flax.training.train_state import TrainState
from gymnax.wrappers.purerl import FlattenObservationWrapper, LogWrapper

CONFIG = {  # the defaults of PureJaxRL's ppo_rnn.py (HIDDEN: its layer width, 128); make_train's config overrides them
    "LR": 2.5e-4,
    "NUM_ENVS": 4,
    "NUM_STEPS": 128,
    "TOTAL_TIMESTEPS": 5e5,
    "UPDATE_EPOCHS": 4,
    "NUM_MINIBATCHES": 4,
    "GAMMA": 0.99,
    "GAE_LAMBDA": 0.95,
    "CLIP_EPS": 0.2,
    "ENT_COEF": 0.01,
    "VF_COEF": 0.5,
    "MAX_GRAD_NORM": 0.5,
    "ANNEAL_LR": True,
    "HIDDEN": 128,
}


class Categorical(NamedTuple):
    """A categorical distribution over the last axis of ``logits`` (f32[..., A])."""

    logits: jnp.ndarray

    def sample(self, seed):
        return jax.random.categorical(seed, self.logits, axis=-1)

    def log_prob(self, action):
        logp = jax.nn.log_softmax(self.logits, axis=-1)
        return jnp.take_along_axis(logp, action[..., None].astype(jnp.int32), axis=-1)[..., 0]

    def entropy(self):
        logp = jax.nn.log_softmax(self.logits, axis=-1)
        return -jnp.sum(jnp.exp(logp) * logp, axis=-1)


class ScannedRNN(nn.Module):
    """A GRU scanned over time: carry f32[N, H], inputs ``(x f32[T, N, D], resets bool[T, N])`` -> f32[T, N, H];
    the carry is zeroed where ``resets`` (the input is an episode's first observation)."""

    hidden: int

    @nn.compact
    def __call__(self, carry, inputs):
        def cell(module, h, step):
            x, reset = step
            h = jnp.where(reset[:, None], jnp.zeros_like(h), h)
            return module(h, x)

        scan = nn.scan(cell, variable_broadcast="params", split_rngs={"params": False}, in_axes=0, out_axes=0)
        return scan(nn.GRUCell(features=self.hidden), carry, inputs)

    @staticmethod
    def initialize_carry(batch: int, hidden: int):
        """f32[batch, hidden] zeros."""
        return jnp.zeros((batch, hidden), jnp.float32)


class ActorCriticRNN(nn.Module):
    """Dense-ReLU, GRU, then policy logits (``action_dim``) and value heads: ``(hidden, (obs f32[T, N, D], dones
    bool[T, N])) -> (hidden, Categorical f32[T, N, A], value f32[T, N])``."""

    action_dim: int
    hidden: int = 128

    @nn.compact
    def __call__(self, hidden, x):
        obs, dones = x
        embedding = nn.relu(nn.Dense(self.hidden, kernel_init=orthogonal(np.sqrt(2)), bias_init=constant(0.0))(obs))
        hidden, embedding = ScannedRNN(self.hidden)(hidden, (embedding, dones))
        actor = nn.relu(nn.Dense(self.hidden, kernel_init=orthogonal(2), bias_init=constant(0.0))(embedding))
        logits = nn.Dense(self.action_dim, kernel_init=orthogonal(0.01), bias_init=constant(0.0))(actor)
        critic = nn.relu(nn.Dense(self.hidden, kernel_init=orthogonal(2), bias_init=constant(0.0))(embedding))
        critic = nn.Dense(1, kernel_init=orthogonal(1.0), bias_init=constant(0.0))(critic)
        return hidden, Categorical(logits), jnp.squeeze(critic, axis=-1)


class Transition(NamedTuple):
    """One step of the rollout (f[N, ...]; the scan stacks f[T, N, ...])."""

    done: jnp.ndarray
    action: jnp.ndarray
    value: jnp.ndarray
    reward: jnp.ndarray
    log_prob: jnp.ndarray
    obs: jnp.ndarray
    info: Any


class Runner(NamedTuple):
    """The carry of the update scan."""

    train_state: TrainState
    env_state: Any
    last_obs: jnp.ndarray  # f32[N, D]
    last_done: jnp.ndarray  # bool[N]
    hstate: jnp.ndarray  # f32[N, H]
    rng: jnp.ndarray


def calculate_gae(traj: Transition, last_val, gamma: float, gae_lambda: float):
    """``(advantages f32[T, N], targets f32[T, N])`` of a rollout with the bootstrap value ``last_val`` (f32[N])."""

    def back(carry, t: Transition):
        gae, next_value = carry
        not_done = 1.0 - t.done.astype(jnp.float32)
        delta = t.reward + gamma * next_value * not_done - t.value
        gae = delta + gamma * gae_lambda * not_done * gae
        return (gae, t.value), gae

    _, advantages = jax.lax.scan(back, (jnp.zeros_like(last_val), last_val), traj, reverse=True, unroll=16)
    return advantages, advantages + traj.value


def make_train(config: dict, make_env: Callable[[], tuple[Any, Any]]):
    """``train(rng) -> {"runner_state", "metric"}``: ``NUM_UPDATES`` PPO updates on the env of ``make_env()`` (a
    gymnax-interface ``(env, env_params)``); ``metric`` is the rollouts' info, leaves f[NUM_UPDATES, NUM_STEPS,
    NUM_ENVS, ...]."""
    config = {**CONFIG, **config}
    num_envs, num_steps, hidden = config["NUM_ENVS"], config["NUM_STEPS"], config["HIDDEN"]
    num_updates = int(config["TOTAL_TIMESTEPS"]) // num_steps // num_envs
    if num_updates < 1 or num_envs % config["NUM_MINIBATCHES"]:
        raise ValueError(f"config: {num_updates} updates, NUM_ENVS {num_envs} / NUM_MINIBATCHES "
                         f"{config['NUM_MINIBATCHES']}: need >= 1 update and whole minibatches")
    env, env_params = make_env()
    env = LogWrapper(FlattenObservationWrapper(env))

    def linear_schedule(count):
        frac = 1.0 - (count // (config["NUM_MINIBATCHES"] * config["UPDATE_EPOCHS"])) / num_updates
        return config["LR"] * frac

    def train(rng):
        network = ActorCriticRNN(env.action_space(env_params).n, hidden)
        rng, key_init, key_reset, key_runner = jax.random.split(rng, 4)
        obs_shape = env.observation_space(env_params).shape
        init_x = (jnp.zeros((1, num_envs, *obs_shape)), jnp.zeros((1, num_envs), bool))
        network_params = network.init(key_init, ScannedRNN.initialize_carry(num_envs, hidden), init_x)
        lr = linear_schedule if config["ANNEAL_LR"] else config["LR"]
        tx = optax.chain(optax.clip_by_global_norm(config["MAX_GRAD_NORM"]), optax.adam(lr, eps=1e-5))
        train_state = TrainState.create(apply_fn=network.apply, params=network_params, tx=tx)
        obsv, env_state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(key_reset, num_envs), env_params)

        def update_step(runner: Runner, _):
            def env_step(runner: Runner, _):
                rng, key_act, key_step = jax.random.split(runner.rng, 3)
                ac_in = (runner.last_obs[None], runner.last_done[None])
                hstate, pi, value = network.apply(runner.train_state.params, runner.hstate, ac_in)
                action = pi.sample(seed=key_act)
                log_prob = pi.log_prob(action)
                value, action, log_prob = value[0], action[0], log_prob[0]
                obsv, env_state, reward, terminated, truncated, info = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
                    jax.random.split(key_step, num_envs), runner.env_state, action, env_params)
                done = terminated | truncated
                transition = Transition(done, action, value, reward, log_prob, runner.last_obs, info)
                return Runner(runner.train_state, env_state, obsv, done, hstate, rng), transition

            initial_hstate = runner.hstate
            runner, traj = jax.lax.scan(env_step, runner, None, num_steps)
            ac_in = (runner.last_obs[None], runner.last_done[None])
            _, _, last_val = network.apply(runner.train_state.params, runner.hstate, ac_in)
            last_val = jnp.where(runner.last_done, 0.0, last_val[0])
            advantages, targets = calculate_gae(traj, last_val, config["GAMMA"], config["GAE_LAMBDA"])

            def update_epoch(carry, _):
                train_state, rng = carry

                def update_minibatch(train_state: TrainState, batch):
                    h0, traj, gae, targets = batch

                    def loss_fn(params):
                        _, pi, value = network.apply(params, h0, (traj.obs, traj.done))
                        log_prob = pi.log_prob(traj.action)
                        value_clipped = traj.value + (value - traj.value).clip(-config["CLIP_EPS"],
                                                                               config["CLIP_EPS"])
                        value_loss = 0.5 * jnp.maximum(jnp.square(value - targets),
                                                       jnp.square(value_clipped - targets)).mean()
                        ratio = jnp.exp(log_prob - traj.log_prob)
                        adv = (gae - gae.mean()) / (gae.std() + 1e-8)
                        clipped = jnp.clip(ratio, 1.0 - config["CLIP_EPS"], 1.0 + config["CLIP_EPS"])
                        actor_loss = -jnp.minimum(ratio * adv, clipped * adv).mean()
                        entropy = pi.entropy().mean()
                        total = actor_loss + config["VF_COEF"] * value_loss - config["ENT_COEF"] * entropy
                        return total, (value_loss, actor_loss, entropy)

                    (total, aux), grads = jax.value_and_grad(loss_fn, has_aux=True)(train_state.params)
                    return train_state.apply_gradients(grads=grads), (total, aux)

                rng, key_perm = jax.random.split(rng)
                permutation = jax.random.permutation(key_perm, num_envs)
                # whole environments per minibatch (the recurrence runs over time): env axis 1, h0's axis 0
                batch = (initial_hstate, traj, advantages, targets)
                shuffled = (jnp.take(batch[0], permutation, axis=0),
                            *jax.tree_util.tree_map(lambda x: jnp.take(x, permutation, axis=1), batch[1:]))

                def split(x, axis):
                    x = x.reshape(x.shape[:axis] + (config["NUM_MINIBATCHES"], -1) + x.shape[axis + 1:])
                    return jnp.moveaxis(x, axis, 0)

                minibatches = (split(shuffled[0], 0),
                               *jax.tree_util.tree_map(lambda x: split(x, 1), shuffled[1:]))
                train_state, losses = jax.lax.scan(update_minibatch, train_state, minibatches)
                return (train_state, rng), losses

            (train_state, rng), _ = jax.lax.scan(update_epoch, (runner.train_state, runner.rng), None,
                                                 config["UPDATE_EPOCHS"])
            return runner._replace(train_state=train_state, rng=rng), traj.info

        runner = Runner(train_state, env_state, obsv, jnp.zeros((num_envs,), bool),
                        ScannedRNN.initialize_carry(num_envs, hidden), key_runner)
        runner, metric = jax.lax.scan(update_step, runner, None, num_updates)
        return {"runner_state": runner, "metric": metric}

    return train


def mean_returns(metric) -> np.ndarray:
    """f64[U]: the mean logged return of the episodes that ended in each update (NaN where none did)."""
    done = np.asarray(metric["returned_episode"])
    rets = np.asarray(metric["returned_episode_returns"])
    out = np.full(done.shape[0], np.nan)
    for u in range(done.shape[0]):
        if done[u].any():
            out[u] = rets[u][done[u]].mean()
    return out


if __name__ == "__main__":
    import time

    import jaxnav

    blocked = np.zeros((16, 16), bool)
    blocked[4, 2:12] = blocked[10, 5:16] = blocked[6:10, 8] = True
    config = {"NUM_ENVS": 16, "NUM_STEPS": 64, "TOTAL_TIMESTEPS": 16 * 64 * 40, "LR": 1e-3, "HIDDEN": 64}
    train = jax.jit(make_train(config, lambda: jaxnav.make(maps=[blocked], goals_per_map=4, starts_per_goal=32,
                                                            max_length=16.0)))
    t0 = time.perf_counter()
    out = jax.block_until_ready(train(jax.random.PRNGKey(0)))
    print(f"{time.perf_counter() - t0:.1f} s")
    print(np.round(mean_returns(out["metric"]), 3))
