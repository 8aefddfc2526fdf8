"""Planning in the carry: a free-space distance-to-goal field over the knowledge window, repaired by sweeps.

The window's graph (:func:`jaxnav.agents.window.edge_masks`): every cell of the window is a node, unknown
cells count as free (the free-space assumption of :mod:`jaxnav.planning.dstar`), move ``k`` is an edge of
octile cost unless it is known illegal (so no corner cutting through known-blocked cells) or leaves the
window. The sources: the goal cell (0) when it lies inside the window, and the goal projected onto the window's
border, each border source starting at its octile distance to the goal:

- ``border="nearest"`` (the design of issue 18): only when the goal lies outside, the one border cell nearest
  the goal (the goal's offset clamped to the window);
- ``border="all"`` (default): always, every border cell. This is the free-space assumption carried past the
  window's edge: the cells outside are unknown (never seen or forgotten), hence free, and a path leaving the
  window at border cell ``b`` costs at least ``octile(b, goal)`` more, so the field is the exact distance in
  the window's graph where it stays inside and a lower bound (admissible) of the free-space distance with
  everything outside free. It keeps a path when the nearest border cell is a known wall, and when the goal
  lies inside but every path to it inside the window is known blocked (a maze's detour leaving the window).

Known-blocked cells are never sources.

**The learned cost map** (``WindowConfig.unknown_cost``, a value-iteration-network-style correction of the
free-space assumption; empty by default): a move from an UNKNOWN cell ``u`` costs ``cost_k * w(u)`` instead of
``cost_k``, with ``w(u) = clip(1 + theta . phi(u), W_MIN, W_MAX)`` and ``phi(u)`` the features of
:data:`jaxnav.agents.window.COST_FEATURES` (a bias and the counts of ``u``'s known-blocked and known-free
neighbours inside the window, sides and corners apart: a 3 x 3 convolution of the window's cell states with the
grid's eight symmetries); known-free cells keep ``w = 1`` (their cost is a fact). ``theta = 0`` is the free-space
field. So the field can learn priors the free-space assumption lacks (unknown cells beside a seen wall are likely
wall; open seen space is cheaper than unseen space) from reward: :mod:`jaxnav.training.fit` fits ``theta`` by
evolution strategies on the training maps, since the field is repaired across steps in the carry and a gradient
through it would be backpropagation through every sweep of every step. ``bound`` then scales by ``W_MAX``.

The field ``D`` f32[M, M] lives in the window's ring slots and is repaired by ``K`` Jacobi sweeps of the
Bellman operator per step::

    D'(u) = min(src(u), min over edges u -k-> v of cost_k + D(v)),   D' = inf where D' > bound

Not ``min(D(u), ...)``: the operator forgets the old value, so values *rise* as well as fall. From any
start ``T^n(D0)(u)`` is the least of the sources' costs over paths of fewer than ``n`` edges and of
``D0`` plus the cost of ``n``-edge walks, and every edge costs at least 1; so after enough sweeps the field is
exactly the distance transform of the window's graph, whatever walls appeared or cells were forgotten
(tested against a Dijkstra twin). A stale value that lost its support rises by at least one per sweep
("count to infinity") until the true value or ``bound`` (the largest finite source plus ``sqrt 2 M^2``, more
than any simple path in the window) is reached; beyond ``bound`` a cell is unreachable (inf). Forgotten
slots restart at inf (:func:`jaxnav.agents.window.shift`). D* Lite instead raises an underconsistent cell
to inf at once and then lowers it; that converges in fewer sweeps after a big rise but needs the queue
order to be correct, which a fixed number of parallel sweeps does not keep; the plain operator is exact in
the limit and, per step, close to it where the agent is (the region that changed is small).

Each sweep copies the field with its wrap rows (:func:`jaxnav.agents.ring.wrap_reader`) and is then one fused pass
that tests each slot's bit in the window's eight edge bit rows (:func:`jaxnav.agents.window.edge_words`, computed
once a step): the row's word broadcast along the row, ANDed with the column's constant bit (a shift by a per-column
count instead was not vectorised by XLA for one agent: down to 0.62x the speed of the byte a slot the bit rows
replaced). An optimization barrier keeps XLA from hoisting eight unpacked masks out of the sweep loop (eight bytes a
slot for every sweep to read). The minimum is a compare and select: XLA's ``min`` propagates NaN and orders -0 below
+0, several instructions a lane on x86, and a field holds neither (sources are octile distances from +0, edges add
positive costs, forgotten or unreachable slots are +inf), so the two agree bit for bit. The first sweep runs outside
the loop, so the reset of forgotten slots fuses into its read (except with two sweeps: see :func:`relax`); ``bound``
reads only the window's border lines and the goal's projection, the only slots a finite source can hold.

:func:`neighbour_distances` (cost to each neighbour plus its field value, inf for a known-illegal move) are
the agent's extra inputs; :func:`field_move` (the lowest ``k`` within :data:`TIE` of their minimum) is the
free-space planner's move on the window: the device teacher's label.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.agents import bits
from jaxnav.agents import coarse as coarse_lib
from jaxnav.agents.ring import inside_window, slot_offsets, wrap_reader
from jaxnav.agents.window import (
    BLOCKED,
    BLOCKED_PLANE,
    CLAUSE_PLANE,
    FREE,
    FREE_PLANE,
    UNKNOWN,
    WindowConfig,
    WindowState,
    edge_words,
    empty_window,
    move_open,
    sense,
)
from jaxnav.moves import DCOL, DROW, IS_DIAGONAL, NUM_MOVES, SQRT2, STEP_COST
from jaxnav.sim.policy import Policy

TIE = 1e-3  # field_move: the lowest move within this of the best (f32 sums of a few hundred steps err ~1e-4)
_COST = np.asarray(STEP_COST, np.float32)
# The logit of a move with no known path: finite, below minus any distance (the field's bound is under
# sqrt2 * 512^2 + the largest source) and ABOVE the masking rule's ILLEGAL_LOGIT (-1e9), so a masked argmax takes a
# legal move with no known path before an illegal one (with -1e30 it took the illegal move and stood still; found by
# the cell-for-cell test against jaxnav.testing.window.NumpyFieldPlanner).
_LOGIT_FLOOR = -1e8
_ILLEGAL_FLOOR = -5e8  # a move the window knows illegal: below every open move, still above ILLEGAL_LOGIT
W_MIN, W_MAX = 0.25, 4.0  # the learned cost map's weights are clipped to this range (every edge costs > 0)


def octile_to_goal(q_row, q_col):
    """f32[...]: octile distance from goal-relative cells ``(q_row, q_col)`` to the goal (0, 0)."""
    a, b = jnp.abs(q_row).astype(jnp.float32), jnp.abs(q_col).astype(jnp.float32)
    return jnp.maximum(a, b) + jnp.float32(SQRT2 - 1.0) * jnp.minimum(a, b)


def sources(cfg: WindowConfig, state: WindowState):
    """f32[M, M]: each slot's source value (module docstring): 0 on the goal inside the window, the octile distance
    to the goal on the border cell(s) the goal is projected on; inf elsewhere and on known-blocked cells."""
    m, half = cfg.size, cfg.size // 2
    centre = state.centre
    orow, ocol = slot_offsets(m, centre)
    oct_ = octile_to_goal((orow + centre[0])[:, None], (ocol + centre[1])[None, :])
    goal = -centre  # the goal's offset from the agent
    near = jnp.clip(goal, -half, half - 1)
    src = jnp.where((orow == near[0])[:, None] & (ocol == near[1])[None, :], oct_, jnp.inf)
    if cfg.border == "all":
        edge = ((orow == -half) | (orow == half - 1))[:, None] | ((ocol == -half) | (ocol == half - 1))[None, :]
        src = jnp.where(edge, oct_, src)  # a goal on the border keeps 0 (its octile)
        if cfg.coarse.on:  # the coarse field's distance of each border cell's block, where known (not the goal's)
            top, bottom, left, right = coarse_lib.border_values(cfg.coarse, state.coarse, m, centre)
            far = jnp.where((orow == -half)[:, None], top[None, :],
                            jnp.where((orow == half - 1)[:, None], bottom[None, :],
                                      jnp.where((ocol == -half)[None, :], left[:, None], right[:, None])))
            goal_cell = (orow == goal[0])[:, None] & (ocol == goal[1])[None, :]
            src = jnp.where(edge & ~goal_cell & jnp.isfinite(far), jnp.maximum(oct_, far), src)
    return jnp.where(bits.unpack(state.blocked_bits), jnp.inf, src).astype(jnp.float32)


def _largest_finite_source(cfg: WindowConfig, state: WindowState, src):
    """f32[]: the largest finite value of ``src`` (:func:`sources`), 0 if none. Only the window's four border lines
    and the goal's projection can hold one, so only those ``4 M + 1`` slots are read (a reduction over the whole
    window would write the masked window out first)."""
    m, half = cfg.size, cfg.size // 2
    centre = state.centre
    lines = jnp.asarray([-half, half - 1], jnp.int32)
    rows, cols = jnp.mod(centre[0] + lines, m), jnp.mod(centre[1] + lines, m)  # the border lines' slots
    near = jnp.mod(centre + jnp.clip(-centre, -half, half - 1), m)  # the projection's slot
    values = jnp.concatenate([src[rows].ravel(), src[:, cols].ravel(), src[near[0], near[1]][None]])
    return jnp.max(jnp.where(jnp.isfinite(values), values, 0.0))


def cost_theta(cfg: WindowConfig, theta=None):
    """f32[5] or None: the cost map's weights to use: ``theta`` if given (traced, for fitting), else the config's
    ``unknown_cost`` (None when empty: the free-space field)."""
    if theta is not None:
        return jnp.asarray(theta, jnp.float32)
    return jnp.asarray(cfg.unknown_cost, jnp.float32) if cfg.unknown_cost else None


def cost_features(cfg: WindowConfig, state: WindowState):
    """4 f32[M, M]: each slot's known-blocked sides, blocked corners, free sides and free corners among the eight
    neighbours of its cell that lie inside the window (:data:`jaxnav.agents.window.COST_FEATURES` after the bias)."""
    m, half = cfg.size, cfg.size // 2
    orow, ocol = slot_offsets(m, state.centre)
    read = wrap_reader(state.cell, 1)
    counts = [jnp.zeros((m, m), jnp.int32) for _ in range(4)]
    for k in range(NUM_MOVES):
        a, b = int(DROW[k]), int(DCOL[k])
        v = read(a, b)
        inside = inside_window(orow, ocol, a, b, half)
        corner = 1 if IS_DIAGONAL[k] else 0
        counts[corner] = counts[corner] + (inside & (v == BLOCKED)).astype(jnp.int32)
        counts[2 + corner] = counts[2 + corner] + (inside & (v == FREE)).astype(jnp.int32)
    return [c.astype(jnp.float32) for c in counts]


def cost_map(cfg: WindowConfig, state: WindowState, theta):
    """f32[M, M]: the weight ``w`` of each slot's step costs (module docstring): ``clip(1 + theta . phi, W_MIN,
    W_MAX)`` on unknown cells, 1 elsewhere; ``theta`` f32[5]. Summed left to right in float32 (the NumPy twin's
    order)."""
    feats = cost_features(cfg, state)
    z = theta[0] + theta[1] * feats[0]
    for i in range(1, 4):
        z = z + theta[i + 1] * feats[i]
    w = jnp.clip(jnp.float32(1.0) + z, jnp.float32(W_MIN), jnp.float32(W_MAX))
    return jnp.where(state.cell == UNKNOWN, w, jnp.float32(1.0))


def _sweep_fn(cfg: WindowConfig, state: WindowState, theta=None, weight=None):
    """The Bellman operator of this window (``D f32[M, M] -> D'``), its edges, sources and cost map fixed
    (implementation notes: module docstring)."""
    with jax.named_scope("window.edges"):  # the scopes name the kernels in a profile (benchmarks/kernel_profile.py)
        edges = jax.lax.optimization_barrier(edge_words(state))  # u32[8 M, W]: a plane a move, computed once
    column = bits.column_bits(cfg.size)  # u32[1, M]: each slot column's bit in its word
    theta = cost_theta(cfg, theta)
    priced = theta is not None or weight is not None
    with jax.named_scope("field.sources"):
        src = sources(cfg, state)
        span = jnp.float32(SQRT2 * cfg.size * cfg.size) * (jnp.float32(W_MAX) if priced else 1.0)
        bound = _largest_finite_source(cfg, state, src) + span
    if weight is None and theta is not None:
        weight = cost_map(cfg, state, theta)

    def sweep(d):
        # The barrier ties the packed edges to the field: without it XLA hoists the eight per-move masks out of
        # the sweep loop, materialising them (eight bytes a slot for every sweep to read instead of one).
        if weight is None:
            d, e = jax.lax.optimization_barrier((d, edges))
        else:
            d, e, w = jax.lax.optimization_barrier((d, edges, weight))
        read = wrap_reader(d, 1)  # padded once, read by eight slices
        best = src
        for k in range(NUM_MOVES):
            nxt = read(int(DROW[k]), int(DCOL[k]))
            step_cost = _COST[k] if weight is None else _COST[k] * w
            is_edge = (bits.spread(bits.plane(e, k, cfg.size)) & column) != 0  # the slot's bit of its row's word
            cand = jnp.where(is_edge, step_cost + nxt, jnp.inf)
            best = jnp.where(cand < best, cand, best)  # the minimum: a field holds no NaN or -0
        return jnp.where(best > bound, jnp.inf, best)

    return sweep


def relax(cfg: WindowConfig, state: WindowState, sweeps: int | None = None, theta=None, weight=None) -> WindowState:
    """``state`` with ``sweeps`` (static, default ``cfg.sweeps``) Jacobi sweeps applied to its field (``theta``: the
    cost map's weights f32[5] instead of the config's; ``weight``: a step-cost weight of every slot f32[M, M] in
    [W_MIN, W_MAX], ring layout, instead of either: the occupancy prior's, :mod:`jaxnav.agents.occupancy`)."""
    count = cfg.sweeps if sweeps is None else sweeps
    if count == 0:
        return state
    sweep = _sweep_fn(cfg, state, theta, weight)
    # The first sweep outside the loop: XLA fuses the field's reset of forgotten slots (:func:`sense`) into its read
    # instead of writing the reset field out as the loop's input. Not for two sweeps: a loop of one trip is inlined,
    # and XLA then fuses the first sweep into the second one's row copy (a concatenation, emitted element by element
    # and recomputing the first sweep at each read): 1.3-2.5x the time of two sweeps in a loop for one agent
    # (benchmarks/README.md).
    first = 0 if count == 2 else 1
    with jax.named_scope("field.sweeps"):
        start = state.field if first == 0 else sweep(state.field)
        return state._replace(field=jax.lax.fori_loop(first, count, lambda _, d: sweep(d), start))


def converge(cfg: WindowConfig, state: WindowState, max_sweeps: int | None = None, theta=None) -> WindowState:
    """``state`` with its field swept until it no longer changes (at most ``max_sweeps``, default ``4 M^2``): the
    exact distance transform of the window's graph (tests, and a reference for the incremental field)."""
    sweep = _sweep_fn(cfg, state, theta)
    limit = 4 * cfg.size * cfg.size if max_sweeps is None else max_sweeps

    def cond(carry):
        i, d, prev = carry
        return (i < limit) & jnp.any(d != prev)

    def body(carry):
        i, d, _ = carry
        return i + 1, sweep(d), d

    d0 = state.field
    _, d, _ = jax.lax.while_loop(cond, body, (jnp.int32(1), sweep(d0), d0))
    return state._replace(field=d)


def observe_step(cfg: WindowConfig, state: WindowState, obs) -> WindowState:
    """The memory's part of a step: sense ``obs`` (f32[11], raw) into the window, then update the coarse level (when
    the config has one: :func:`jaxnav.agents.coarse.update`); the field is left to :func:`relax`."""
    state = sense(cfg, state, obs)
    if cfg.coarse.on:
        state = state._replace(coarse=coarse_lib.update(cfg.coarse, state.coarse, state.cell, state.field,
                                                        state.centre))
    return state


def step(cfg: WindowConfig, state: WindowState, obs, theta=None) -> WindowState:
    """One step of the planner in the carry: :func:`observe_step`, then ``cfg.sweeps`` sweeps of the field
    (``theta``: :func:`relax`'s). One agent; vmap it."""
    return relax(cfg, observe_step(cfg, state, obs), theta=theta)


def neighbour_open(state: WindowState):
    """bool[8]: for each move ``k`` from the agent's cell, whether the window does not know it illegal (at the agent's
    own cell exactly ``ranges > 0``: the cell was just sensed)."""
    m = state.field.shape[0]
    with jax.named_scope("field.move"):
        near = jnp.mod(state.centre[:, None] + jnp.arange(-2, 3, dtype=jnp.int32)[None, :], m)  # i32[2, 5]
        blocked, free, clause = bits.bits_at(  # bool[3, 5, 5] around the agent, one gather
            state.known, near[0], near[1], m)[jnp.asarray([BLOCKED_PLANE, FREE_PLANE, CLAUSE_PLANE])]
        return jnp.stack(move_open(lambda a, b: blocked[2 + a, 2 + b], lambda a, b: free[2 + a, 2 + b],
                                   lambda a, b: clause[2 + a, 2 + b]))


def _distances(state: WindowState, open_):
    """f32[8]: ``cost_k`` plus the field at each neighbour, inf where ``open_`` (bool[8]) is False."""
    m = state.field.shape[0]
    with jax.named_scope("field.move"):
        ends = state.field[jnp.mod(state.centre[0] + DROW, m), jnp.mod(state.centre[1] + DCOL, m)]  # f32[8]
        return jnp.where(open_, jnp.asarray(_COST) + ends, jnp.inf)


def _move(dist, open_):
    """i32[]: :func:`field_move` from the neighbour distances and the open moves."""
    with jax.named_scope("field.move"):
        best = jnp.min(dist)
        candidates = jnp.where(jnp.isfinite(best), dist <= best + jnp.float32(TIE), open_)
        return jnp.argmax(candidates).astype(jnp.int32)


def neighbour_distances(state: WindowState):
    """f32[8]: for each move ``k`` from the agent's cell, ``cost_k`` plus the field at its end; inf where the move is
    known illegal (or no path is known from there)."""
    return _distances(state, neighbour_open(state))


def field_move(state: WindowState):
    """i32[]: the free-space planner's move: the lowest ``k`` whose neighbour distance is within :data:`TIE` of the
    least; while no path is known yet (the field has not reached the agent) the lowest move not known illegal, never
    a move into a wall the window knows (0 when every move is known illegal)."""
    open_ = neighbour_open(state)
    return _move(_distances(state, open_), open_)


def field_logits(state: WindowState):
    """f32[8]: ``-neighbour_distances`` where finite, :data:`_LOGIT_FLOOR` on a move with no known path,
    :data:`_ILLEGAL_FLOOR` on a known-illegal one, and :data:`TIE` added on :func:`field_move`, so the plain or
    masked argmax is the field's move: under the paper's plain argmax the planner never walks into a wall its window
    knows, not even before its field has reached it."""
    open_ = neighbour_open(state)
    dist = _distances(state, open_)
    floor = jnp.where(open_, jnp.float32(_LOGIT_FLOOR), jnp.float32(_ILLEGAL_FLOOR))
    logits = jnp.where(jnp.isfinite(dist), -dist, floor)
    return logits + jnp.where(jnp.arange(NUM_MOVES) == _move(dist, open_), jnp.float32(TIE), 0.0)


@functools.cache
def field_policy(cfg: WindowConfig) -> Policy:
    """The free-space planner on the window as a :class:`~jaxnav.sim.policy.Policy`: the carry is the
    :class:`WindowState`, the logits :func:`field_logits` (its argmax is :func:`field_move`); no parameters. Cached: one
    config gives one object, so the rollout's jit cache hits when the same planner is rolled out again."""
    cfg.validate()

    def apply(params, carry, obs, key):
        carry = step(cfg, carry, obs)
        return carry, field_logits(carry)

    return Policy(name=field_name(cfg), init_carry=lambda: empty_window(cfg), apply=apply)


def field_name(cfg: WindowConfig) -> str:
    """``window-field-mM-kK``, then ``-cCxBkSwW`` with a coarse level (C x C blocks of B cells, S sweeps, wall_cost W),
    and ``-costed`` when the window has a learned cost map."""
    c = cfg.coarse
    coarse = f"-c{c.size}x{c.block}k{c.sweeps}w{c.wall_cost:g}" if c.on else ""
    return f"window-field-m{cfg.size}-k{cfg.sweeps}{coarse}" + ("-costed" if cfg.unknown_cost else "")


@functools.cache
def costed_field_policy(cfg: WindowConfig) -> Policy:
    """The planner on the window with the cost map's weights as its parameters (f32[5], traced: one compiled
    rollout for every ``theta``; what :mod:`jaxnav.training.fit` evaluates). Cached as :func:`field_policy`."""
    cfg.validate()

    def apply(params, carry, obs, key):
        carry = step(cfg, carry, obs, theta=params)
        return carry, field_logits(carry)

    return Policy(name=f"window-field-m{cfg.size}-k{cfg.sweeps}-fit", init_carry=lambda: empty_window(cfg),
                  apply=apply)


__all__ = ["TIE", "W_MAX", "W_MIN", "converge", "cost_features", "cost_map", "cost_theta", "costed_field_policy",
           "field_logits", "field_move", "field_name", "field_policy", "neighbour_distances", "neighbour_open",
           "observe_step", "octile_to_goal", "relax", "sources", "step"]
