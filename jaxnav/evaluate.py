"""``python -m jaxnav.evaluate``: the paper's online tests, curves, pictures and the report of a run folder
(the library: :mod:`jaxnav.evaluation.experiments`). A robot run folder (its parsed ``config.yaml`` says
``task: robot``) goes to :func:`jaxnav.robot.commands.evaluate` instead."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from jaxnav.cli import ArgumentParser, nonneg_int, positive_float, positive_int
from jaxnav.errors import JaxnavError, cli_main
from jaxnav.evaluation.experiments import (
    PROTOCOL_NAMES,
    SAFETY_MODES,
    EvalSettings,
    Evaluation,
    default_test_maps,
    drop_training_maps,
    evaluate,
    load_agents,
    run_windows,
    select_agents,
    training_scenario_files,
    with_safety,
    with_safety_names,
    write_curves_csv,
    write_pictures,
)
from jaxnav.evaluation.problems import (
    SPLITS,
    _map_name_of_file,
    discover_families,
    keep_families,
    split_families,
)
from jaxnav.evaluation.report import json_summary, results_markdown, results_payload
from jaxnav.reporting.tables import write_results
from jaxnav.robot import commands as robot_commands
from jaxnav.sim.distributed import initialize
from jaxnav.training.presets import read_kind


def _lengths(text: str) -> tuple[float, ...]:
    parts = [p for p in text.replace(" ", "").split(",") if p]
    if not parts:
        raise argparse.ArgumentTypeError(f"{text!r}: give comma-separated lengths, e.g. 25,50,100")
    return tuple(sorted({positive_float(p) for p in parts}))


def _names(text: str) -> tuple[str, ...]:
    parts = [p for p in text.replace(" ", "").split(",") if p]
    if not parts:
        raise argparse.ArgumentTypeError(f"{text!r}: give comma-separated agent names, e.g. lstm,greedy,dstar-lite")
    return tuple(dict.fromkeys(parts))


def _families(text: str) -> tuple[str, ...]:
    parts = [p for p in text.replace(" ", "").split(",") if p]
    if not parts:
        raise argparse.ArgumentTypeError(f"{text!r}: give comma-separated family names, e.g. dao,maze-8,random-25")
    return tuple(dict.fromkeys(parts))


def _factor(text: str) -> float:
    value = float(text) if text.replace(".", "", 1).isdigit() else -1.0
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: give a factor >= 0 (0: no generous budget)")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m jaxnav.evaluate``."""
    p = ArgumentParser(
        prog="python -m jaxnav.evaluate",
        description="The paper's online tests: A* and every trained agent of a run on the same sampled problems "
                    "(Tables IV-VI), optional success-vs-length curves (Figures 8-9) and protocol pieces; "
                    "writes results.md, results.json and pictures into the run folder.")
    p.add_argument("--run", required=True, type=Path, help="the training run folder (python -m jaxnav.train)")
    p.add_argument("--maps", nargs="+", type=Path, metavar="DIR",
                   help="Moving AI folders or .map.scen files (default: freshly generated test maps maze-8, random-25)")
    p.add_argument("--families", type=_families, metavar="NAME,NAME,...",
                   help="keep only these families of the given maps, e.g. dao,maze-8,random-25 (default: all found)")
    p.add_argument("--split", choices=SPLITS, default="all",
                   help="which maps of each family: all (default), dev (sorted by map name, even positions: for "
                        "choosing settings) or test (odd positions: for reporting); see docs/protocols.md")
    p.add_argument("--agents", type=_names, metavar="A1,A2,...",
                   help="agents to run beside A* (always the reference): the run's models (lstm, mlp) and the "
                        "classic online planners greedy, bug2, lrta, dstar-lite, replan-astar; "
                        "window-field-mM-kK (the free-space planner on an M-cell window, K sweeps a step) and "
                        "window-field-mM-kK-costed (the run's own window with its learned cost map) "
                        "(default: the run's models,greedy,bug2,lrta,dstar-lite); occupancy-xP with --prior")
    p.add_argument("--prior", type=Path, default=None, metavar="OCC_RUN",
                   help="an occupancy run (python -m jaxnav.train --config occupancy): adds the agents occupancy-xP, "
                        "the free-space planner on its window with unknown cells priced 1 + P x its network's "
                        "probability, for each of its prices (name them in --agents)")
    p.add_argument("--generous-factor", type=_factor, default=EvalSettings.generous_factor, metavar="F",
                   help="also the strict protocol's success with F x the A* steps as the budget (default 10; 0: no)")
    p.add_argument("--paths-per-map", type=positive_int, default=5, metavar="N", help="problems per map (default 5)")
    p.add_argument("--maps-per-family", type=positive_int, default=10, metavar="M", help="maps per family (default 10)")
    p.add_argument("--max-length", type=positive_float, default=300.0, metavar="L",
                   help="longest optimal path length drawn (default 300)")
    p.add_argument("--seed", type=nonneg_int, metavar="S",
                   help="problem sampling seed (default 0; a robot run: its config's eval.seed)")
    p.add_argument("--problems-per-bin", type=positive_int, metavar="N",
                   help="a robot run: problems per distance bin (default: the config's eval.problems_per_bin)")
    p.add_argument("--beams", type=robot_commands.beam_counts, default=(), metavar="N,N,...",
                   help="a robot run: also drive the same trials with scanners of these beam counts over [-90, +90) "
                        "deg (e.g. 180,360,720; the trained scanner has 720)")
    p.add_argument("--protocol", choices=("strict", "paper", "both"), default="strict",
                   help="strict (default), paper (the authors' rules) or both side by side")
    p.add_argument("--safe-moves", choices=SAFETY_MODES, default="as-trained",
                   help="each model's own safety (it never takes a move its ranges show illegal; model setting "
                        "safe_moves): as-trained (default), on, off, or both (the model beside its twin with the "
                        "setting flipped, named KEY-safe or KEY-unsafe); the weights are the run's")
    p.add_argument("--curves", action="store_true", help="also success rate vs max path length (CSV + PNG)")
    p.add_argument("--curve-lengths", type=_lengths, default=EvalSettings.curve_lengths, metavar="L1,L2,...",
                   help="length limits of the curves (default 25,50,...,300)")
    p.add_argument("--curve-paths", type=positive_int, default=2000, metavar="N",
                   help="problems per curve point, at most (default 2000)")
    p.add_argument("--planner-curve-paths", type=positive_int, default=200, metavar="N",
                   help="problems per curve point for the classic planners, at most (default 200; D* Lite takes "
                        "about 0.1 s a path)")
    p.add_argument("--pieces", action="store_true",
                   help="also measure the protocol pieces one at a time (corner cutting, goal radius, budget, "
                        "move rule, sampling)")
    p.add_argument("--piece-paths", type=positive_int, default=1000, metavar="N",
                   help="problems per protocol piece, at most (default 1000)")
    p.add_argument("--time-paths", type=nonneg_int, default=50, metavar="N",
                   help="problems timed alone, batch of 1, per family and agent (default 50; 0: no agent timing)")
    p.add_argument("--timing-batch", type=positive_int, default=2048, metavar="N",
                   help="batch size of the amortized time (default 2048)")
    p.add_argument("--no-plots", action="store_true", help="write no PNG files")
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    p.add_argument("--coordinator", metavar="HOST:PORT",
                   help="run as one of --num-processes processes (jax.distributed, on CPU over TCP): the agents' "
                        "problems are split between them and gathered; process 0 listens here and writes the files")
    p.add_argument("--num-processes", type=positive_int, default=1, metavar="N",
                   help="processes in the program (default 1; needs --coordinator when > 1)")
    p.add_argument("--process-id", type=nonneg_int, default=0, metavar="I", help="this process, 0..N-1 (default 0)")
    return p


def _print_summary(ev: Evaluation) -> None:
    for spec in ev.specs:
        for res in ev.tables[spec.name]:
            parts = []
            for name, st in res.stats.items():
                low, high = st.interval
                parts.append(f"{name} {100 * st.success_rate:.0f}% [{100 * low:.0f}-{100 * high:.0f}]")
            print(f"{spec.name:6s} {res.family:10s} ({len(res.problems)} problems): " + ", ".join(parts))
        for t in ev.curve_timings.get(spec.name, []):
            print(f"{spec.name:6s} curves, {t['agent']}: {t['problems']} problems ({', '.join(t['families'])}) in "
                  f"{t['run_s']:.2f} s (+ {t['compile_s']:.2f} s compile)")


def run_kind(run: Path) -> str:
    """What a run folder holds, from its parsed ``config.yaml`` (:func:`jaxnav.training.presets.read_kind`);
    ``supervised`` when there is none (the grid loader then names what is missing)."""
    path = Path(run) / "config.yaml"
    if not path.is_file():
        return "supervised"
    return read_kind(path)[0]


def with_split_note(markdown: str, split: str) -> str:
    """``results.md`` with one line under its header saying which part of the dev / test split the figures
    come from; unchanged for ``all``."""
    if split == "all":
        return markdown
    note = (f"Maps: the **{split}** part of the dev / test split only (each family's maps sorted by name, "
            f"{'even' if split == 'dev' else 'odd'} positions; `docs/protocols.md`): "
            + ("figures for choosing settings, not for reporting." if split == "dev" else
               "figures to report, on maps not used to choose settings."))
    lines = markdown.split("\n")
    at = next((i + 1 for i, line in enumerate(lines) if line.startswith("Run `")), 1)
    return "\n".join(lines[:at] + ["", note] + lines[at:])


def evaluate_occupancy(args, command: str) -> int:
    """An ``algo: occupancy`` run: its calibration on the given maps (:mod:`jaxnav.evaluation.occupancy`), written
    to ``calibration.md`` / ``calibration.json`` in the run folder."""
    from jaxnav.evaluation import occupancy as occ_eval
    from jaxnav.fileio import atomic_write_text

    given = {"--agents": args.agents is not None, "--prior": args.prior is not None,
             "--protocol": args.protocol != "strict",
             "--safe-moves": args.safe_moves != "as-trained", "--curves": args.curves, "--pieces": args.pieces,
             "--problems-per-bin": args.problems_per_bin is not None, "--beams": bool(args.beams),
             "--coordinator": args.coordinator is not None, "--num-processes": args.num_processes > 1}
    for flag, on in given.items():
        if on:
            raise JaxnavError(f"{flag}: not for an occupancy run (algo: occupancy), whose report is a calibration")
    sources = args.maps if args.maps else default_test_maps()
    families = split_families(keep_families(discover_families(sources), args.families), args.split)
    report = occ_eval.calibrate(args.run, families, args.paths_per_map, args.maps_per_family, args.max_length,
                                0 if args.seed is None else args.seed)
    report["command"], report["split"] = command, args.split
    run_dir = Path(args.run)
    md = with_split_note(occ_eval.calibration_markdown(report, command), args.split)
    atomic_write_text(run_dir / "calibration.md", md)
    atomic_write_text(run_dir / "calibration.json", json.dumps(report, indent=1, allow_nan=False) + "\n")
    for line in occ_eval.summary_lines(report):
        print(line)
    print(f"wrote {run_dir / 'calibration.md'} and {run_dir / 'calibration.json'}")
    if args.json:
        print(json.dumps(report["families"], allow_nan=False))
    return 0


@cli_main
def main(argv: list[str] | None = None) -> int:
    """``python -m jaxnav.evaluate``: tables, curves, pictures and report into the run folder."""
    args = build_parser().parse_args(argv)
    command = "python -m jaxnav.evaluate " + " ".join(sys.argv[1:] if argv is None else argv)
    if run_kind(args.run) == "robot":  # the laser-scanner robot (issue 12)
        for flag, given in (("--split", args.split != "all"), ("--families", args.families is not None),
                            ("--safe-moves", args.safe_moves != "as-trained"), ("--prior", args.prior is not None)):
            if given:
                raise JaxnavError(f"{flag}: only for a grid run; a robot run (task: robot) draws its own problems")
        return robot_commands.evaluate(args.run, args.problems_per_bin, args.seed, plots=not args.no_plots,
                                       as_json=args.json, command=command, beams=args.beams)
    if run_kind(args.run) == "occupancy":  # the occupancy network: its calibration, not an agent's tables
        return evaluate_occupancy(args, command)
    if args.problems_per_bin is not None:
        raise JaxnavError("--problems-per-bin: only for a robot run (task: robot); a grid run takes --paths-per-map")
    if args.beams:
        raise JaxnavError("--beams: only for a robot run (task: robot)")
    if args.seed is None:
        args.seed = 0
    if args.num_processes > 1 or args.coordinator is not None:
        if args.coordinator is None:
            raise JaxnavError("--num-processes > 1 needs --coordinator HOST:PORT (process 0's address)")
        initialize(args.coordinator, args.num_processes, args.process_id)
    writer = args.process_id == 0  # every process computes the same report; process 0 writes it
    run, models = load_agents(args.run)
    models = with_safety(run, models, args.safe_moves)
    if args.prior is not None:
        from jaxnav.evaluation.occupancy import prior_agents

        models = {**models, **prior_agents(args.prior)}
    agents = select_agents(models, with_safety_names(args.agents, models), run_windows(run))
    sources = args.maps if args.maps else default_test_maps()
    # the dev / test split is made on the maps as given (before the run's own maps are dropped), so the same
    # folders always give the same parts
    chosen = split_families(keep_families(discover_families(sources), args.families), args.split)
    families, dropped = drop_training_maps(chosen, training_scenario_files(run))
    if dropped:
        print(f"note: left out {len(dropped)} map(s) the run trained or validated on: "
              + ", ".join(_map_name_of_file(Path(p)) for p in dropped), file=sys.stderr)
    if not families:
        raise JaxnavError("every map given is one the run trained or validated on; give held-apart test maps")
    settings = EvalSettings(
        paths_per_map=args.paths_per_map, maps_per_family=args.maps_per_family, max_length=args.max_length,
        seed=args.seed, time_paths=max(args.time_paths, 1), timing_batch=args.timing_batch,
        curve_lengths=tuple(args.curve_lengths), curve_paths=args.curve_paths, piece_paths=args.piece_paths,
        planner_curve_paths=args.planner_curve_paths,
        generous_factor=args.generous_factor, split=args.split,
    )
    protocols = PROTOCOL_NAMES if args.protocol == "both" else (args.protocol,)
    ev = evaluate(agents, families, protocols, settings, curves=args.curves, pieces=args.pieces,
                  timing=args.time_paths > 0)
    if ev.left_out_note():
        print(f"note: {ev.left_out_note()}", file=sys.stderr)
    run_dir = Path(args.run)
    if not writer:
        _print_summary(ev)
        if args.json:
            print(json.dumps(json_summary(ev), allow_nan=False))
        return 0
    if not args.no_plots:
        ev.files.update(write_pictures(ev, run, run_dir / "eval", ev.cache.grids))
    elif args.curves:
        ev.files.update(write_curves_csv(ev, run_dir / "eval"))

    md, js = write_results(run_dir, with_split_note(results_markdown(ev, settings, command, run_dir), args.split),
                           results_payload(ev, settings, command, run_dir))
    _print_summary(ev)
    print(f"wrote {md} and {js}" + (f" and {len(ev.files)} more files under {run_dir / 'eval'}" if ev.files else ""))
    if args.json:
        print(json.dumps(json_summary(ev), allow_nan=False))
    return 0



if __name__ == "__main__":
    sys.exit(main())
