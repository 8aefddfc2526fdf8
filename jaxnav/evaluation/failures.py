"""Teacher-forced diagnostics of a trained run on its own validation stream.

``python -m jaxnav.diagnose --run RUN [--json]`` replays the validation step stream through
every model of the run (the carry reset at each path start, as in training) and reports, per
model: accuracy, how often the argmax is an illegal move (range 0), accuracy by distance to
the goal, and how often the prediction and the label repeat the previous move (the
copy-the-last-move shortcut of imitation learning).
"""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.sim.sensing import DISTANCE, PREV_ACTION, RANGE_SLICE

DISTANCE_BINS = ((0.0, 1.01), (1.01, 1.5), (1.5, 3.0), (3.0, 10.0), (10.0, 50.0), (50.0, float("inf")))


def diagnose_logits(logits: np.ndarray, obs: np.ndarray, action: np.ndarray, path_start: np.ndarray) -> dict:
    """The diagnostics of ``logits`` f32[N, 8] against labels ``action`` i32[N] on raw ``obs`` f32[N, 11]."""
    pred = logits.argmax(-1)
    right = pred == action
    illegal = obs[:, RANGE_SLICE][np.arange(len(pred)), pred] == 0
    distance = obs[:, DISTANCE]
    prev = obs[:, PREV_ACTION].astype(np.int64)
    inner = ~path_start
    bins = []
    for lo, hi in DISTANCE_BINS:
        m = (distance >= lo) & (distance < hi)
        bins.append({"from": lo, "to": hi, "steps": int(m.sum()),
                     "accuracy": float(right[m].mean()) if m.any() else None})
    return {
        "steps": int(len(pred)),
        "accuracy": float(right.mean()),
        "illegal_argmax": float(illegal.mean()),
        "by_distance": bins,
        "prediction_repeats_previous": float((pred == prev)[inner].mean()),
        "label_repeats_previous": float((action == prev)[inner].mean()),
    }


def diagnose_run(run_dir: str | Path) -> dict:
    """``{model: diagnostics}`` for every model of the run folder, on its validation stream."""
    from jaxnav.training import trainer as train
    from jaxnav.training.runs import load_run

    run = load_run(run_dir)
    val = train.load_streams(run.config.data, progress=False).val
    out = {}
    for name, agent in run.agents.items():
        forward = jax.jit(train.policy_forward(agent.policy))
        logits = np.asarray(forward(agent.params, jnp.asarray(val.obs)[None], jnp.asarray(val.path_start)[None]))[0]
        out[name] = diagnose_logits(logits, val.obs, val.action, val.path_start)
    return out


def format_report(report: dict) -> str:
    """A readable text of :func:`diagnose_run`'s result."""
    lines = []
    for name, d in report.items():
        lines.append(f"{name}: {d['steps']} validation steps, accuracy {100 * d['accuracy']:.2f} %, "
                     f"argmax illegal {100 * d['illegal_argmax']:.3f} %")
        for b in d["by_distance"]:
            acc = "-" if b["accuracy"] is None else f"{100 * b['accuracy']:.1f} %"
            lines.append(f"  distance [{b['from']:g}, {b['to']:g}): {b['steps']:5d} steps, accuracy {acc}")
        lines.append(f"  repeats the previous move: prediction {100 * d['prediction_repeats_previous']:.1f} %, "
                     f"label {100 * d['label_repeats_previous']:.1f} %")
    return "\n".join(lines)
