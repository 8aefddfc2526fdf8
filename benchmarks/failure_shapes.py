"""Failure shapes of a run's first model on held-apart Moving AI maps (issue 10's "which failures remain").

``PYTHONPATH=. python benchmarks/failure_shapes.py RUN``: per family (8 Dragon Age maps, 4 maze-8, 4 random-25;
25 problems of length <= 300 each, seed 0) the strict-protocol rollout with recorded cells, and of the failed
walks: the median share of steps spent on already visited cells (loops), how many came within 3 cells of the
goal (overshoots) and the median of end distance over start distance (progress made). One JSON line a family.
"""
import glob
import json
import sys

import numpy as np

from jaxnav.maps.mapio import load_pair
from jaxnav.planning.optimal import step_counts
from jaxnav.sim.bank import batch_of, build_bank
from jaxnav.sim.rollout import rollout
from jaxnav.sim.rules import Protocol
from jaxnav.training.runs import load_run

run = load_run(sys.argv[1])
name = run.config.models[0].model_key
policy, params = run.agents[name].policy, run.agents[name].params
fams = {"dao": sorted(glob.glob("/work/shared/movingai/dao/*.scen"))[::20][:8],
        "maze-8": sorted(glob.glob("/work/shared/movingai/maze/maze512-8-*.scen"))[:4],
        "random-25": sorted(glob.glob("/work/shared/movingai/random/random512-25-*.scen"))[:4]}
rng = np.random.default_rng(0)
for fam, files in fams.items():
    pairs = [load_pair(f) for f in files]
    grids = [g for g, _ in pairs]
    bank = build_bank(grids)
    mi, st, go, op = [], [], [], []
    for m, (_, s) in enumerate(pairs):
        ok = np.flatnonzero((s.optimal > 0) & (s.optimal <= 300))
        for j in rng.choice(ok, min(25, len(ok)), replace=False):
            mi.append(m)
            st.append(s.start[j])
            go.append(s.goal[j])
            op.append(s.optimal[j])
    mi, st, go = np.array(mi), np.array(st), np.array(go)
    steps = step_counts([g.blocked for g in grids], mi, st, go)
    batch = batch_of(bank, [g.name for g in grids], mi, st, go, np.array(op), steps)
    res = rollout(policy, params, bank, batch, Protocol.strict(), record_cells=True)
    fail = np.flatnonzero(~res.success)
    rev, near, far_end = [], 0, []
    for i in fail:
        c = res.cells[i, : res.steps[i] + 1]
        rev.append(1 - len({tuple(x) for x in c}) / len(c))
        d = np.sqrt(((c - go[i]) ** 2).sum(1))
        near += d.min() <= 3
        far_end.append(d[-1] / max(np.sqrt(((st[i] - go[i]) ** 2).sum()), 1))
    rev = np.array(rev)
    print(json.dumps({"run": sys.argv[1], "family": fam, "problems": len(mi), "success": float(res.success.mean()),
                      "failed": len(fail), "failed_revisit_share_median": float(np.median(rev)) if len(rev) else None,
                      "failed_with_half_steps_revisits": int((rev >= 0.5).sum()),
                      "failed_came_within_3_cells": int(near),
                      "failed_end_dist_over_start_dist_median": float(np.median(far_end)) if far_end else None}))
