"""Training speed: sequences per second of the jitted update, and the default run's time to the
paper's accuracy.

    python benchmarks/train.py                 # update throughput + the default run (datasets cached)
    python benchmarks/train.py --skip-run      # update throughput only
    python benchmarks/train.py --batch-sizes 1 4 16 --repeats 9

Update throughput: one optimizer step over a batch of 512-step sequences from the default
training stream, compiled apart (``.lower().compile()``, timed separately), then the median
of ``--repeats`` calls. Rows: the fused LSTM forward of :func:`jaxnav.agents.networks.sequence_logits`
(the training path), the baseline of stepping the Flax ``LSTMCell`` policy one step at a time
(:func:`jaxnav.training.trainer.policy_forward`), and the MLP; plus one whole epoch as the ``lax.scan``
of updates against a Python loop of jitted updates.

The default run: ``python -m jaxnav.train``'s config (``--models`` picks which), trained into a
temporary folder; prints the run's wall seconds when validation accuracy first reached 88.6%
and the total.
"""

from __future__ import annotations

import argparse
import functools
import os
import platform
import statistics
import sys
import tempfile
import time

import jax


def _median_seconds(fn, args, repeats: int) -> float:
    jax.block_until_ready(fn(*args))  # warm
    times = []
    for _ in range(repeats):
        tic = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - tic)
    return statistics.median(times)


def bench_updates(seqs, batch_sizes, repeats: int) -> list[dict]:
    """Rows of (variant, batch, compile s, update ms, sequences/s)."""
    from jaxnav.agents.config import ModelConfig
    from jaxnav.agents.networks import flax_policy
    from jaxnav.training import optim
    from jaxnav.training import trainer as train

    opt = optim.make_optimizer(optim.OptimizerSpec("adam", 0.05))
    variants = {
        "lstm fused (training path)": (ModelConfig(kind="lstm"), None),
        "lstm stepped LSTMCell policy (baseline)": (ModelConfig(kind="lstm"), "policy"),
        "mlp": (ModelConfig(kind="mlp"), None),
    }
    rows = []
    for name, (cfg, how) in variants.items():
        forward = train.policy_forward(flax_policy(cfg)) if how == "policy" else train.model_forward(cfg)
        state = train.init_state(cfg, opt, jax.random.key(0))
        for b in batch_sizes:
            batch = jax.tree_util.tree_map(lambda a, b=b: a[:b], seqs)
            tic = time.perf_counter()
            step = jax.jit(functools.partial(train.update, forward, opt, 1e-5)).lower(state, batch).compile()
            compile_s = time.perf_counter() - tic
            sec = _median_seconds(step, (state, batch), repeats)
            rows.append({"variant": name, "batch": b, "compile_s": compile_s, "update_ms": 1e3 * sec,
                         "seq_per_s": b / sec})
    return rows


def bench_epoch(seqs, batch_size: int, repeats: int) -> list[dict]:
    """One epoch of the fused LSTM: the scanned epoch program against a Python loop of updates."""
    from jaxnav.agents.config import ModelConfig
    from jaxnav.training import optim
    from jaxnav.training import trainer as train

    cfg = ModelConfig(kind="lstm")
    opt = optim.make_optimizer(optim.OptimizerSpec("adam", 0.05))
    fwd = train.model_forward(cfg)
    state = train.init_state(cfg, opt, jax.random.key(0))
    key = jax.random.key(1)
    epoch = jax.jit(functools.partial(train.train_epoch, fwd, opt, 1e-5, batch_size)).lower(state, key, seqs).compile()
    batches = train.epoch_batches(key, seqs, batch_size)
    nb = int(batches.action.shape[0])
    one = jax.tree_util.tree_map(lambda a: a[0], batches)
    step = jax.jit(functools.partial(train.update, fwd, opt, 1e-5)).lower(state, one).compile()
    slices = [jax.tree_util.tree_map(lambda a, i=i: a[i], batches) for i in range(nb)]

    def loop(state):
        for b in slices:
            state, _ = step(state, b)
        return state

    scanned = _median_seconds(epoch, (state, key, seqs), repeats)
    looped = _median_seconds(loop, (state,), repeats)
    n = nb * batch_size
    return [{"variant": f"epoch as lax.scan ({nb} updates of {batch_size})", "seconds": scanned, "seq_per_s": n / scanned},
            {"variant": "epoch as a Python loop of jitted updates", "seconds": looped, "seq_per_s": n / looped}]


def bench_default_run(models: str) -> dict:
    """The default config trained into a temporary folder; its time to the target and total."""
    import dataclasses

    from jaxnav.training import config as C
    from jaxnav.training import trainer as train

    cfg = C.Config()
    if models:
        cfg = C.apply_set(cfg, f"models={models}")
    cfg = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, checkpoint_every=1000))
    with tempfile.TemporaryDirectory() as tmp:
        tic = time.perf_counter()
        summary = train.run(cfg, os.path.join(tmp, "run"), progress=True)
        total = time.perf_counter() - tic
    return {"summary": summary, "total": total}


def machine() -> str:
    """One line about this machine."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            names = [line.split(":", 1)[1].strip() for line in fh if line.startswith("model name")]
        if names:
            cpu = names[0]
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, jax {jax.__version__} on {jax.devices()[0].platform}"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--batch-sizes", type=int, nargs="+", default=[1, 4, 16])
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--skip-run", action="store_true", help="do not time the default run")
    p.add_argument("--models", default="lstm", help="models of the default run to time (default: lstm)")
    args = p.parse_args(argv)

    from jaxnav.training import config as C
    from jaxnav.training import trainer as train

    print(f"machine: {machine()}")
    streams = train.load_streams(C.DataConfig(), progress=True)
    seqs = jax.device_put(train.make_sequences(streams.train.obs, streams.train.action, streams.train.path_start, 512))
    print(f"training stream: {len(streams.train.action)} steps = {seqs.action.shape[0]} sequences of 512\n")

    print("| update (one optimizer step) | batch | compile s | update ms | sequences/s |")
    print("|---|---:|---:|---:|---:|")
    for r in bench_updates(seqs, args.batch_sizes, args.repeats):
        print(f"| {r['variant']} | {r['batch']} | {r['compile_s']:.2f} | {r['update_ms']:.2f} | {r['seq_per_s']:.0f} |")
    print()
    print("| epoch (fused LSTM, batch 4) | seconds | sequences/s |")
    print("|---|---:|---:|")
    for r in bench_epoch(seqs, 4, max(3, args.repeats // 2)):
        print(f"| {r['variant']} | {r['seconds']:.3f} | {r['seq_per_s']:.0f} |")
    if not args.skip_run:
        print()
        res = bench_default_run(args.models)
        s = res["summary"]
        print("| default run | params | val accuracy | wall s to 88.6% | train s | total s |")
        print("|---|---:|---:|---:|---:|---:|")
        for key, m in s["models"].items():
            to = m["seconds_to_target"]
            print(f"| {key} | {m['params']} | {100 * m['val_accuracy']:.2f}% | "
                  f"{'-' if to is None else f'{to:.1f}'} | {m['train_seconds']:.1f} | {res['total']:.1f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
