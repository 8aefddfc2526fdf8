"""The robot's LSTM (Figure 6's shape: one LSTM layer of ``hidden`` cells, then a dense layer to 5 classes).

Parameters are a plain dict pytree; the input is the 12-number state of :mod:`jaxnav.robot.features`,
scaled by a fixed, parameter-free :func:`scale_inputs`. :func:`sequence_logits` runs whole
sequences (training); :func:`step_logits` one step (online), tested equal.
"""

from __future__ import annotations

import math
import zipfile
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.robot import features as F


class Scaling(NamedTuple):
    """Static input-scaling settings."""

    range_cap: float = 30.0
    distance_cap: float = 20.0
    angle_gain: float = 1.0  # the goal angle and the heading enter as gain x angle / pi
    goal_section: bool = False  # one more input computed from the 12: how far the ranges reach towards the goal
    world_angle: bool = False  # input 9 is the world bearing (labels.goal_angle: world), not the relative angle


def input_size(scaling: Scaling) -> int:
    """The width of :func:`scale_inputs`' output: 12, or 13 with ``goal_section``."""
    return F.NUM_FEATURES + int(scaling.goal_section)


def goal_reach(x, world_angle: bool = False):
    """f32[...]: how far the ranges reach towards the goal, from the 12 inputs ``x`` f32[..., 12] alone.

    The mean range in the goal's direction (the 8 section means read at the goal angle relative to the
    heading, linearly between section centres) against the goal distance, as ``log(range / distance)``
    clipped to [-3, 3] / 3: above 0 where the sensed free space reaches the goal, below where something
    is sensed in front of it; -1 for a goal behind (outside the scanner's [-90, +90] deg). A fixed function of
    the paper's inputs (no new information, no parameters): the look-up "is the goal's section open?" that
    the 12-cell LSTM cannot learn from 3,000 samples.
    """
    rel = x[..., F.ANGLE] - x[..., F.HEADING] if world_angle else x[..., F.ANGLE]
    rel = (rel + math.pi) % (2 * math.pi) - math.pi
    width = math.pi / F.NUM_SECTIONS
    pos = jnp.clip((rel + math.pi / 2) / width - 0.5, 0.0, F.NUM_SECTIONS - 1.0)  # section-centre coordinate
    lo = jnp.floor(pos).astype(jnp.int32)
    hi = jnp.minimum(lo + 1, F.NUM_SECTIONS - 1)
    sections = x[..., F.SECTIONS]
    r_lo = jnp.take_along_axis(sections, lo[..., None], axis=-1)[..., 0]
    r_hi = jnp.take_along_axis(sections, hi[..., None], axis=-1)[..., 0]
    frac = pos - lo
    reach = (1.0 - frac) * r_lo + frac * r_hi
    margin = jnp.clip(jnp.log((reach + 0.05) / (x[..., F.DISTANCE] + 0.05)), -3.0, 3.0) / 3.0
    return jnp.where(jnp.abs(rel) <= math.pi / 2, margin, -1.0)


def scale_inputs(x, scaling: Scaling):
    """f32[..., 12] -> f32[..., input_size]: log ranges and distance in [0, 1], angle_gain x angles / pi,
    class / 4 (and :func:`goal_reach` with ``goal_section``)."""
    r = jnp.log1p(jnp.clip(x[..., F.SECTIONS], 0.0, scaling.range_cap)) / math.log1p(scaling.range_cap)
    d = jnp.log1p(jnp.clip(x[..., F.DISTANCE:F.DISTANCE + 1], 0.0, scaling.distance_cap))
    d = d / math.log1p(scaling.distance_cap)
    ang = x[..., F.ANGLE:F.HEADING + 1] * (scaling.angle_gain / math.pi)
    prev = x[..., F.PREV_ACTION:F.PREV_ACTION + 1] / (F.NUM_ACTIONS - 1)
    parts = [r, d, ang, prev]
    if scaling.goal_section:
        parts.append(goal_reach(x, scaling.world_angle)[..., None])
    return jnp.concatenate(parts, axis=-1)


def init_params(key, hidden: int, inputs: int = F.NUM_FEATURES, classes: int = F.NUM_ACTIONS) -> dict:
    """The parameter dict: ``lstm`` {wi f32[12, 4H], wh f32[H, 4H], b f32[4H]}, ``out`` {w f32[H, 5], b f32[5]}."""
    k1, k2, k3 = jax.random.split(key, 3)
    b = jnp.zeros(4 * hidden).at[hidden:2 * hidden].set(1.0)  # forget-gate bias 1
    return {
        "lstm": {"wi": jax.random.normal(k1, (inputs, 4 * hidden)) / math.sqrt(inputs),
                 "wh": jax.nn.initializers.orthogonal()(k2, (hidden, 4 * hidden)), "b": b},
        "out": {"w": jax.random.normal(k3, (hidden, classes)) / math.sqrt(hidden), "b": jnp.zeros(classes)},
    }


def init_carry(hidden: int, batch: tuple[int, ...] = ()):
    """The zero carry ``(c, h)``, two f32[*batch, H]."""
    return jnp.zeros(batch + (hidden,)), jnp.zeros(batch + (hidden,))


def members(params) -> int:
    """0 for one network; K for an ensemble (every leaf stacked on a leading axis of K)."""
    return int(params["lstm"]["wh"].shape[0]) if params["lstm"]["wh"].ndim == 3 else 0


def carry_for(params, batch: tuple[int, ...] = ()):
    """The zero carry for ``params``: two f32[*batch, H], or f32[K, *batch, H] for an ensemble of K."""
    k, hidden = members(params), params["lstm"]["wh"].shape[-2]
    return init_carry(hidden, ((k,) if k else ()) + batch)


def _cell(p, carry, x):
    c, h = carry
    z = x @ p["wi"] + h @ p["wh"] + p["b"]
    i, f, g, o = jnp.split(z, 4, axis=-1)
    c = jax.nn.sigmoid(f) * c + jax.nn.sigmoid(i) * jnp.tanh(g)
    h = jax.nn.sigmoid(o) * jnp.tanh(c)
    return c, h


def step_logits(params, scaling: Scaling, carry, x):
    """(carry, f32[..., 5]): one step from raw states ``x`` f32[..., 12]; an ensemble averages its logits."""
    if members(params):
        carry, logits = jax.vmap(lambda p, c: step_logits(p, scaling, c, x))(params, carry)
        return carry, logits.mean(0)
    carry = _cell(params["lstm"], carry, scale_inputs(x, scaling))
    return carry, carry[1] @ params["out"]["w"] + params["out"]["b"]


def sequence_logits(params, scaling: Scaling, x, reset):
    """f32[S, T, 5]: logits of sequences ``x`` f32[S, T, 12]; the carry restarts where ``reset`` bool[S, T]."""
    if members(params):
        return jax.vmap(lambda p: sequence_logits(p, scaling, x, reset))(params).mean(0)
    hidden = params["lstm"]["wh"].shape[0]
    carry = init_carry(hidden, (x.shape[0],))

    def body(carry, xs):
        xt, rt = xs
        carry = jax.tree_util.tree_map(lambda a: jnp.where(rt[:, None], 0.0, a), carry)
        return step_logits(params, scaling, carry, xt)

    _, logits = jax.lax.scan(body, carry, (jnp.swapaxes(x, 0, 1), jnp.swapaxes(reset, 0, 1)))
    return jnp.swapaxes(logits, 0, 1)


def save_params(path, params) -> None:
    """Write ``params`` as an .npz atomically (keys ``lstm/wi`` ...)."""
    import io

    from jaxnav.fileio import atomic_write_bytes

    flat = {f"{a}/{b}": np.asarray(v) for a, d in params.items() for b, v in d.items()}
    buf = io.BytesIO()
    np.savez(buf, **flat)
    atomic_write_bytes(path, buf.getvalue())


def load_params(path) -> dict:
    """The parameter dict saved by :func:`save_params`; JaxnavError naming the file when unreadable."""
    from jaxnav.errors import JaxnavError

    try:
        with np.load(path) as z:
            out: dict = {}
            for k in z.files:
                a, b = k.split("/")
                out.setdefault(a, {})[b] = jnp.asarray(z[k])
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as err:
        # np.load says "pickled (object) data" for any file that is not an .npy / .npz archive
        damaged = isinstance(err, ValueError | EOFError | zipfile.BadZipFile)
        why = "not a NumPy .npz archive (damaged or truncated?)" if damaged else str(err)
        raise JaxnavError(f"{path}: cannot read parameters: {why}") from None
    if set(out) != {"lstm", "out"}:
        raise JaxnavError(f"{path}: not robot LSTM parameters")
    return out
