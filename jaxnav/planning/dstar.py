"""D* Lite (Koenig & Likhachev 2002, the optimized version with ``km``) and its oracle twin, a full A*
replan every step, both over the agent's knowledge map (Numba, one problem per call).

The planners' graph (free-space assumption): every cell of the map is a node, unknown cells count as
free; move ``k`` from ``u`` is an edge (octile cost) unless it is known illegal
(:mod:`jaxnav.planning.knowledge`: a known-blocked end, a diagonal whose 2x2 square is known not all
free -- so no corner cutting -- or leaving the map). The graph is symmetric and only loses edges as the
agent learns. Both plan backwards from the goal (``g`` = cost to the goal, heuristic = octile distance to
the agent) and after each move sense. Two variants of each:

- ``dstar_kernel`` / ``replan_astar_kernel`` (the registry's ``dstar-lite`` and ``replan-astar``): the
  papers' termination (D* Lite stops when the start is consistent and the top key is not below the start's;
  A* when the start is closed; A*'s heuristic scaled by :data:`HSCALE` to break ties; D* Lite keeps the
  consistent octile heuristic, which its correctness needs). D* Lite moves by the legal move ``k``
  (range > 0) minimising
  ``cost_k + g(next)`` (lowest ``k`` within :data:`TIE` of the best), A* by the first move of its path. Both
  walk a shortest path of the current knowledge graph, but ties between equally short paths may send them
  different ways (and then they learn different things).
- ``*_ties_kernel`` (``dstar-lite-ties``, ``replan-astar-ties``): both searches also settle every node whose
  key ties the start's (D* Lite: ``k1(top) <= k1(start) + TIE``; A*: ``f(top) <= g(start) + TIE``), so every
  optimal neighbour has its exact ``g``, and both use the D* Lite move rule above: the two take the same
  move at every step (the oracle test). Settling the ties costs much more on open maps (with the octile
  heuristic a whole parallelogram of cells ties), so the default variants do not.

D* Lite repairs only the edges that sensing removed (the knowledge's change list). ``g(start) = inf`` means
the goal is unreachable on what is known: GAVE_UP. The goal is the goal cell itself (a protocol
goal radius only ends the walk earlier).

Memory per problem of an H x W map: the knowledge (4 bytes a cell plus 74 KB) and ``g``, ``rhs`` f64 and
an indexed heap (two f64 keys, i32 node, i32 slot): 44 bytes a cell for D* Lite (11.5 MB on 512x512);
A* uses ``g`` and a neighbour copy f64, an i8 parent move, an i32 stamp and the heap: 45 bytes a cell.
"""

from __future__ import annotations

import numba
import numpy as np

from jaxnav.moves import DCOL64, DROW64, STEP_COST, octile
from jaxnav.planning.knowledge import knowledge_buffers, sense_steps
from jaxnav.planning.planners import GAVE_UP, SUCCESS, TIMEOUT, advance, at_goal

TIE = 1e-9
# The default variants scale the heuristic by this: among cells of equal f they expand those nearer the agent
# first. It never changes the optimum: below a length of 10^4 two different octile lengths differ by more
# than 1e-8 * 10^4 (|a + b sqrt 2| >= 1/(3 b) for integers a, b, b < 10^4), so it only breaks ties.
HSCALE = 1.0 + 1e-8



# ----------------------------------------------------------------------------- indexed binary heap


@numba.njit(cache=True, nogil=True)
def _less(a1, a2, an, b1, b2, bn):
    return a1 < b1 or (a1 == b1 and (a2 < b2 or (a2 == b2 and an < bn)))


@numba.njit(cache=True, nogil=True)
def _swap(hk1, hk2, hn, pos, i, j):
    hk1[i], hk1[j] = hk1[j], hk1[i]
    hk2[i], hk2[j] = hk2[j], hk2[i]
    hn[i], hn[j] = hn[j], hn[i]
    pos[hn[i]] = i
    pos[hn[j]] = j


@numba.njit(cache=True, nogil=True)
def _sift(hk1, hk2, hn, pos, i, size):
    while i > 0:
        p = (i - 1) // 2
        if _less(hk1[i], hk2[i], hn[i], hk1[p], hk2[p], hn[p]):
            _swap(hk1, hk2, hn, pos, i, p)
            i = p
        else:
            break
    while True:
        a, b, m = 2 * i + 1, 2 * i + 2, i
        if a < size and _less(hk1[a], hk2[a], hn[a], hk1[m], hk2[m], hn[m]):
            m = a
        if b < size and _less(hk1[b], hk2[b], hn[b], hk1[m], hk2[m], hn[m]):
            m = b
        if m == i:
            break
        _swap(hk1, hk2, hn, pos, i, m)
        i = m


@numba.njit(cache=True, nogil=True)
def heap_set(hk1, hk2, hn, pos, size, node, k1, k2):
    """Insert ``node`` with key (k1, k2) or change its key; returns the new size."""
    i = pos[node]
    if i < 0:
        i = size
        size += 1
        hn[i] = node
        pos[node] = i
    hk1[i], hk2[i] = k1, k2
    _sift(hk1, hk2, hn, pos, i, size)
    return size


@numba.njit(cache=True, nogil=True)
def heap_remove(hk1, hk2, hn, pos, size, node):
    """Remove ``node`` if present; returns the new size."""
    i = pos[node]
    if i < 0:
        return size
    size -= 1
    if i != size:
        _swap(hk1, hk2, hn, pos, i, size)
    pos[node] = -1
    if i < size:
        _sift(hk1, hk2, hn, pos, i, size)
    return size


# ----------------------------------------------------------------------------- D* Lite


@numba.njit(cache=True, nogil=True)
def _key(g, rhs, u, width, sr, sc, km, hscale):
    m = min(g[u], rhs[u])
    return m + hscale * octile(u // width, u % width, sr, sc) + km, m


@numba.njit(cache=True, nogil=True)
def _best_rhs(illegal, g, u, width):
    """min over the edges u -> v of cost + g(v)."""
    bits = illegal.flat[u]
    best = np.inf
    for k in range(8):
        if not (bits >> k) & 1:
            v = u + DROW64[k] * width + DCOL64[k]
            best = min(best, STEP_COST[k] + g[v])
    return best


@numba.njit(cache=True, nogil=True)
def _update_vertex(g, rhs, hk1, hk2, hn, pos, size, u, width, sr, sc, km, hscale):
    if g[u] != rhs[u]:
        k1, k2 = _key(g, rhs, u, width, sr, sc, km, hscale)
        return heap_set(hk1, hk2, hn, pos, size, u, k1, k2)
    return heap_remove(hk1, hk2, hn, pos, size, u)


@numba.njit(cache=True, nogil=True)
def _compute(illegal, g, rhs, hk1, hk2, hn, pos, size, goal, width, sr, sc, km, settle, hscale):
    """ComputeShortestPath (with ``settle`` also settling the nodes whose k1 ties the start's); returns
    (heap size, expansions)."""
    s = sr * width + sc
    expanded = 0
    while size > 0:
        ks1, ks2 = _key(g, rhs, s, width, sr, sc, km, hscale)
        if settle:
            if not (hk1[0] <= ks1 + TIE) and rhs[s] == g[s]:
                break
        elif not (hk1[0] < ks1 or (hk1[0] == ks1 and hk2[0] < ks2)) and rhs[s] <= g[s]:
            break
        u = hn[0]
        o1, o2 = hk1[0], hk2[0]
        n1, n2 = _key(g, rhs, u, width, sr, sc, km, hscale)
        if o1 < n1 or (o1 == n1 and o2 < n2):
            size = heap_set(hk1, hk2, hn, pos, size, u, n1, n2)
            continue
        expanded += 1
        bits = illegal.flat[u]
        if g[u] > rhs[u]:
            g[u] = rhs[u]
            size = heap_remove(hk1, hk2, hn, pos, size, u)
            for k in range(8):
                if not (bits >> k) & 1:
                    v = u + DROW64[k] * width + DCOL64[k]
                    if v != goal and STEP_COST[k] + g[u] < rhs[v]:
                        rhs[v] = STEP_COST[k] + g[u]
                        size = _update_vertex(g, rhs, hk1, hk2, hn, pos, size, v, width, sr, sc, km, hscale)
        else:
            g_old = g[u]
            g[u] = np.inf
            for k in range(8):
                if not (bits >> k) & 1:
                    v = u + DROW64[k] * width + DCOL64[k]
                    if v != goal and rhs[v] == STEP_COST[k] + g_old:
                        rhs[v] = _best_rhs(illegal, g, v, width)
                        size = _update_vertex(g, rhs, hk1, hk2, hn, pos, size, v, width, sr, sc, km, hscale)
            if u != goal:
                rhs[u] = _best_rhs(illegal, g, u, width)
            size = _update_vertex(g, rhs, hk1, hk2, hn, pos, size, u, width, sr, sc, km, hscale)
    return size, expanded


@numba.njit(cache=True, nogil=True)
def choose_move(steps, g, r, c, width):
    """The legal move (range > 0) minimising cost + g(next), lowest index within TIE of the best; -1 if none."""
    best = np.inf
    for k in range(8):
        if steps[k, r, c] > 0:
            best = min(best, STEP_COST[k] + g[(r + DROW64[k]) * width + c + DCOL64[k]])
    if not best < np.inf:
        return -1
    for k in range(8):
        if steps[k, r, c] > 0 and STEP_COST[k] + g[(r + DROW64[k]) * width + c + DCOL64[k]] <= best + TIE:
            return k
    return -1


@numba.njit(cache=True, nogil=True)
def _dstar_init(g, rhs, pos, goal, width, sr, sc):
    g[:] = np.inf
    rhs[:] = np.inf
    pos[:] = -1
    rhs[goal] = 0.0
    return 0


@numba.njit(cache=True, nogil=True)
def replan_after_sensing(restart, illegal, changed, changed_old, meta, g, rhs, hk1, hk2, hn, pos, size, goal, width,
                         r, c, km, last_r, last_c, hscale):
    """D* Lite's step after sensing at the start (r, c): with ``restart`` (the first cell, or the change list
    overflowed) plan from scratch; else, when edges changed, add the start's move to ``km`` and repair the
    vertices whose edges became illegal. Returns ``(size, km, last_r, last_c)``; the caller runs :func:`_compute`."""
    gr, gc = goal // width, goal % width
    if restart:
        size = _dstar_init(g, rhs, pos, goal, width, r, c)
        size = heap_set(hk1, hk2, hn, pos, size, goal, hscale * octile(gr, gc, r, c), 0.0)
        return size, 0.0, r, c
    if meta[0] > 0:
        km += hscale * octile(last_r, last_c, r, c)
        last_r, last_c = r, c
        for i in range(meta[0]):
            u = changed[i]
            removed = illegal.flat[u] & ~changed_old[i]
            for kk in range(8):
                if (removed >> kk) & 1 and u != goal:
                    v = u + DROW64[kk] * width + DCOL64[kk]
                    if rhs[u] == STEP_COST[kk] + g[v]:
                        rhs[u] = _best_rhs(illegal, g, u, width)
            size = _update_vertex(g, rhs, hk1, hk2, hn, pos, size, u, width, r, c, km, hscale)
    return size, km, last_r, last_c


@numba.njit(cache=True, nogil=True)
def dstar_kernel(steps, sr, sc, gr, gc, budget, goal_r2, trials, cells, trial_lengths):
    """D* Lite with the free-space assumption over the knowledge map (the paper's termination)."""
    return dstar_run(steps, sr, sc, gr, gc, budget, goal_r2, cells, trial_lengths, False)


@numba.njit(cache=True, nogil=True)
def dstar_ties_kernel(steps, sr, sc, gr, gc, budget, goal_r2, trials, cells, trial_lengths):
    """D* Lite settling every tie with the start's key: step for step the same walk as the A* twin."""
    return dstar_run(steps, sr, sc, gr, gc, budget, goal_r2, cells, trial_lengths, True)


@numba.njit(cache=True, nogil=True)
def dstar_run(steps, sr, sc, gr, gc, budget, goal_r2, cells, trial_lengths, settle):
    """D* Lite with the free-space assumption over the knowledge map (see the module docstring)."""
    hscale = 1.0  # HSCALE makes h inconsistent, and D* Lite's neighbour g values then go wrong (tested)
    height, width = steps.shape[1], steps.shape[2]
    cells_n = height * width
    cell, illegal, clause, mark, queue, changed, changed_old, meta = knowledge_buffers(height, width)
    g = np.empty(cells_n)
    rhs = np.empty(cells_n)
    hk1 = np.empty(cells_n)
    hk2 = np.empty(cells_n)
    hn = np.empty(cells_n, np.int32)
    pos = np.empty(cells_n, np.int32)
    goal = gr * width + gc
    r, c, n, length = sr, sc, 0, 0.0
    cells[0, 0], cells[0, 1] = r, c
    trial_lengths[:] = np.nan
    if at_goal(r, c, gr, gc, goal_r2):
        trial_lengths[0] = 0.0
        return SUCCESS, 0, 0.0
    sense_steps(cell, illegal, clause, mark, queue, changed, changed_old, meta, steps[:, r, c], r, c)
    size, km, last_r, last_c = replan_after_sensing(True, illegal, changed, changed_old, meta, g, rhs, hk1, hk2, hn,
                                                    pos, 0, goal, width, r, c, 0.0, r, c, hscale)
    size, _ = _compute(illegal, g, rhs, hk1, hk2, hn, pos, size, goal, width, r, c, km, settle, hscale)
    status = TIMEOUT
    while n < budget:
        k = choose_move(steps, g, r, c, width)
        if k < 0:
            status = GAVE_UP
            break
        r, c, n, length = advance(r, c, k, n, length, cells)
        if at_goal(r, c, gr, gc, goal_r2):
            status = SUCCESS
            break
        sense_steps(cell, illegal, clause, mark, queue, changed, changed_old, meta, steps[:, r, c], r, c)
        size, km, last_r, last_c = replan_after_sensing(meta[1] != 0, illegal, changed, changed_old, meta, g, rhs, hk1,
                                                        hk2, hn, pos, size, goal, width, r, c, km, last_r, last_c,
                                                        hscale)
        size, _ = _compute(illegal, g, rhs, hk1, hk2, hn, pos, size, goal, width, r, c, km, settle, hscale)
    if status == SUCCESS:
        trial_lengths[0] = length
    return status, n, length


# ----------------------------------------------------------------------------- the A* twin


@numba.njit(cache=True, nogil=True)
def astar_back(illegal, g, pmove, stamp, base, hk1, hk2, hn, pos, goal, sr, sc, width, settle):
    """Backward A* from ``goal`` towards (sr, sc) on the knowledge graph until the start is closed (with
    ``settle``: every node with f <= g(start) + TIE); ``g`` and ``pmove`` (the move from the cell to its
    parent, towards the goal) are valid where ``stamp >= base`` (base + 1 = closed). Returns expansions."""
    s = sr * width + sc
    hscale = 1.0 if settle else HSCALE
    stamp[goal] = base
    g[goal] = 0.0
    size = heap_set(hk1, hk2, hn, pos, 0, goal, hscale * octile(goal // width, goal % width, sr, sc), 0.0)
    fstar = np.inf
    expanded = 0
    while size > 0:
        if hk1[0] > fstar + TIE:
            break
        u = hn[0]
        size = heap_remove(hk1, hk2, hn, pos, size, u)
        stamp[u] = base + 1
        expanded += 1
        if u == s:
            fstar = g[u]
            if not settle:
                break
        bits = illegal.flat[u]
        for k in range(8):
            if not (bits >> k) & 1:
                v = u + DROW64[k] * width + DCOL64[k]
                if stamp[v] == base + 1:
                    continue
                cand = g[u] + STEP_COST[k]
                if stamp[v] < base or cand < g[v]:
                    stamp[v] = base
                    g[v] = cand
                    pmove[v] = (k + 4) % 8
                    f = cand + hscale * octile(v // width, v % width, sr, sc)
                    size = heap_set(hk1, hk2, hn, pos, size, v, f, cand)
    for i in range(size):  # leave the heap slots clean for the next search
        pos[hn[i]] = -1
    return expanded


@numba.njit(cache=True, nogil=True)
def _astar_move(steps, g, gv, pmove, stamp, base, r, c, goal, width, settle):
    """The move after a backward search: the path's first move, or (``settle``) the :func:`choose_move` rule
    on the settled g; -1 if the start was not reached."""
    s = r * width + c
    if stamp[s] != base + 1 or s == goal:
        return -1
    if not settle:
        k = pmove[s]
        return k if steps[k, r, c] > 0 else -1
    for kk in range(8):  # g of the neighbours, inf where not reached in this search
        if steps[kk, r, c] > 0:
            v = (r + DROW64[kk]) * width + c + DCOL64[kk]
            gv[v] = g[v] if stamp[v] >= base else np.inf
    return choose_move(steps, gv, r, c, width)


@numba.njit(cache=True, nogil=True)
def replan_astar_kernel(steps, sr, sc, gr, gc, budget, goal_r2, trials, cells, trial_lengths):
    """Full backward A* on the knowledge map after every move, taking the first move of its path."""
    return replan_astar_run(steps, sr, sc, gr, gc, budget, goal_r2, cells, trial_lengths, False)


@numba.njit(cache=True, nogil=True)
def replan_astar_ties_kernel(steps, sr, sc, gr, gc, budget, goal_r2, trials, cells, trial_lengths):
    """The oracle twin of :func:`dstar_ties_kernel`: A* settling all ties, the same move choice."""
    return replan_astar_run(steps, sr, sc, gr, gc, budget, goal_r2, cells, trial_lengths, True)


@numba.njit(cache=True, nogil=True)
def replan_astar_run(steps, sr, sc, gr, gc, budget, goal_r2, cells, trial_lengths, settle):
    """Full backward A* on the knowledge map after every move (see the module docstring)."""
    height, width = steps.shape[1], steps.shape[2]
    cells_n = height * width
    cell, illegal, clause, mark, queue, changed, changed_old, meta = knowledge_buffers(height, width)
    g = np.empty(cells_n)
    gv = np.empty(cells_n)
    pmove = np.zeros(cells_n, np.int8)
    stamp = np.zeros(cells_n, np.int32)
    hk1 = np.empty(cells_n)
    hk2 = np.empty(cells_n)
    hn = np.empty(cells_n, np.int32)
    pos = np.full(cells_n, -1, np.int32)
    goal = gr * width + gc
    r, c, n, length = sr, sc, 0, 0.0
    cells[0, 0], cells[0, 1] = r, c
    trial_lengths[:] = np.nan
    if at_goal(r, c, gr, gc, goal_r2):
        trial_lengths[0] = 0.0
        return SUCCESS, 0, 0.0
    status = TIMEOUT
    base = 1
    while n < budget:
        sense_steps(cell, illegal, clause, mark, queue, changed, changed_old, meta, steps[:, r, c], r, c)
        astar_back(illegal, g, pmove, stamp, base, hk1, hk2, hn, pos, goal, r, c, width, settle)
        k = _astar_move(steps, g, gv, pmove, stamp, base, r, c, goal, width, settle)
        base += 2
        if k < 0:
            status = GAVE_UP
            break
        r, c, n, length = advance(r, c, k, n, length, cells)
        if at_goal(r, c, gr, gc, goal_r2):
            status = SUCCESS
            break
    if status == SUCCESS:
        trial_lengths[0] = length
    return status, n, length


__all__ = ["TIE", "astar_back", "choose_move", "dstar_kernel", "dstar_run", "dstar_ties_kernel", "heap_remove",
           "heap_set", "replan_after_sensing", "replan_astar_kernel", "replan_astar_run", "replan_astar_ties_kernel"]
