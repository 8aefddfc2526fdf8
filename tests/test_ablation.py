"""The table of what each stage adds (:mod:`jaxnav.reporting.stages`, ``python -m jaxnav.ablation``): its means and
ranges against the runs' own entries, the planners beside, and the one-line errors (other problems, a missing agent
or run, a malformed --stage). The table from a real evaluation: ``tests/test_evaluate.py``."""

from __future__ import annotations

import json

import pytest

import jaxnav
import jaxnav.ablation as ablation_cmd
from jaxnav.errors import JaxnavError
from jaxnav.reporting.stages import Cell, Stage, ablation_table, parse_stage, read_results

FAMILIES = ("dao", "maze-8")


def entry(rate: float, generous: float | None, collisions: int = 0) -> dict:
    return {"success_rate": rate, "generous_success_rate": generous, "collisions": collisions, "paths": 10}


def results(agents: dict[str, tuple[float, float, float, int]], problems=(("a.map", 1), ("b.map", 2))) -> dict:
    """A results.json of the evaluation's shape: agent -> (strict, strict 10x, paper, paper collisions)."""
    def protocol(which: str) -> dict:
        fams = {}
        for i, f in enumerate(FAMILIES):
            rows = {}
            for name, (strict, generous, paper, coll) in agents.items():
                shift = 0.01 * i  # a family's figures differ from the other's
                rows[name] = (entry(strict + shift, generous + shift) if which == "strict"
                              else entry(paper + shift, None, coll + i))
            fams[f] = {"agents": rows, "problems": [list(p) for p in problems]}
        return {"families": fams}
    return {"protocols": {"strict": protocol("strict"), "paper": protocol("paper")}}


def test_cells_are_the_mean_and_range_of_the_seeds():
    runs = {"s0": results({"net": (0.70, 0.80, 0.90, 3), "dstar-lite": (0.75, 0.99, 0.99, 0), "greedy": (.4, .4, .5, 0)}),
            "s1": results({"net": (0.74, 0.82, 0.92, 1)}),
            "s2": results({"net": (0.72, 0.87, 0.91, 2)}),
            "t": results({"field": (0.69, 0.79, 0.88, 0)})}
    table = ablation_table([Stage("teacher", "field", ("t",)), Stage("+ network", "net", ("s0", "s1", "s2"))],
                     results=runs)
    assert [r.label for r in table.rows] == ["teacher", "+ network", "dstar-lite", "greedy"]
    net = table.rows[1].cells
    assert net["strict"]["dao"].values == (0.70, 0.74, 0.72)
    assert net["strict"]["maze-8"].mean == pytest.approx(0.73)
    assert net["strict-10x"]["dao"].low == 0.80 and net["strict-10x"]["dao"].high == 0.87
    assert net["paper-collisions"]["maze-8"].values == (4, 2, 3)  # the second family's collisions are +1
    assert table.rows[2].cells["strict"]["dao"].values == (0.75,)  # D* Lite from the run that evaluated it
    assert table.problems == {"dao": 2, "maze-8": 2}
    md = table.markdown()
    assert "| + network | `net` | 3 | 72.0 (70.0-74.0) / 73.0 (71.0-75.0) |" in md
    assert "| teacher | `field` | 1 | 69.0 / 70.0 |" in md
    assert "2.0 (1-3) / 3.0 (2-4)" in md  # collisions: mean to a decimal, range whole
    payload = table.payload()
    assert payload["rows"][1]["views"]["paper"]["dao"]["values"] == [0.90, 0.92, 0.91]
    json.dumps(payload, allow_nan=False)


def test_cell_text():
    assert Cell((0.75,)).text(True) == "75.0"
    assert Cell((0.5, 0.75)).text(True) == "62.5 (50.0-75.0)"
    assert Cell((0, 0, 0)).text(False) == "0" and Cell((1.0, 1.0)).text(True) == "100.0"  # seeds that agree
    assert Cell((1, 2)).text(False) == "1.5 (1-2)"


def test_other_problems_are_an_error_naming_the_run():
    a = results({"net": (0.7, 0.8, 0.9, 0)})
    b = results({"net": (0.7, 0.8, 0.9, 0)}, problems=(("a.map", 1), ("b.map", 3)))
    with pytest.raises(JaxnavError, match=r"^b: other problems than a on dao \(strict\)"):
        ablation_table([Stage("x", "net", ("a", "b"))], beside=(), results={"a": a, "b": b})


def test_other_rules_are_an_error_naming_the_run():
    a = results({"net": (0.7, 0.8, 0.9, 0)})
    b = results({"net": (0.7, 0.8, 0.9, 0)})
    b["settings"] = {"generous_factor": 5}
    with pytest.raises(JaxnavError, match=r"^b: evaluated under other rules than a \(a protocol's settings or "):
        ablation_table([Stage("x", "net", ("a", "b"))], beside=(), results={"a": a, "b": b})
    b = results({"net": (0.7, 0.8, 0.9, 0)})
    b["protocols"]["paper"]["simulator"] = {"cut_corners": True}
    with pytest.raises(JaxnavError, match=r"^b: evaluated under other rules than a"):
        ablation_table([Stage("x", "net", ("a", "b"))], beside=(), results={"a": a, "b": b})


def test_missing_pieces_are_one_line_errors(tmp_path):
    a = results({"net": (0.7, 0.8, 0.9, 0)})
    with pytest.raises(JaxnavError, match=r"^a: no agent 'lstm' on dao \(strict\) for 'x'; it has net$"):
        ablation_table([Stage("x", "lstm", ("a",))], beside=(), results={"a": a})
    with pytest.raises(JaxnavError, match=r"^'dstar-lite': in no run of the table"):
        ablation_table([Stage("x", "net", ("a",))], results={"a": a})
    with pytest.raises(JaxnavError, match=r"^view 'lax': not one of strict, strict-10x, paper, paper-collisions$"):
        ablation_table([Stage("x", "net", ("a",))], beside=(), views=("lax",), results={"a": a})
    strict_only = {"protocols": {"strict": a["protocols"]["strict"]}}
    with pytest.raises(JaxnavError, match=r"no paper protocol on family 'dao' \(evaluate with --protocol both\)"):
        ablation_table([Stage("x", "net", ("a",))], beside=(), results={"a": strict_only})
    with pytest.raises(JaxnavError, match=r"results.json: not found \(evaluate the run first"):
        read_results(tmp_path)
    (tmp_path / "results.json").write_text("{")
    with pytest.raises(JaxnavError, match=r"results.json: unreadable JSON"):
        read_results(tmp_path)


@pytest.mark.parametrize("text", ["net@run", "x=net", "x=@run", "=net@run", "x=net@"])
def test_a_malformed_stage_is_a_one_line_error(text):
    with pytest.raises(JaxnavError, match=r"expected LABEL=AGENT@RUN\[,RUN...\]"):
        parse_stage(text)


def test_parse_stage():
    assert parse_stage(" + network = planner11@runs/s0, runs/s1") == Stage("+ network", "planner11",
                                                                          ("runs/s0", "runs/s1"))


def test_command_prints_and_writes_the_table_atomically(tmp_path, capsys):
    for name, rate in (("s0", 0.7), ("s1", 0.8)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "results.json").write_text(json.dumps(results({"net": (rate, 0.9, 0.9, 0),
                                                                          "greedy": (0.4, 0.4, 0.4, 0)})))
    out = tmp_path / "table.md"
    argv = ["--stage", f"+ network=net@{tmp_path / 's0'},{tmp_path / 's1'}", "--beside", "greedy", "--views",
            "strict,paper-collisions", "--out", str(out), "--json"]
    assert ablation_cmd.main(argv) == 0
    printed = capsys.readouterr().out.strip().splitlines()
    assert json.loads(printed[-1])["rows"][0]["views"]["strict"]["dao"]["values"] == [0.7, 0.8]
    assert "| + network | `net` | 2 | 75.0 (70.0-80.0) / 76.0 (71.0-81.0) | 0 / 1 |" in printed
    assert out.read_text().startswith("| stage | agent | seeds | strict, 2x the A* steps: dao / maze-8 |")
    assert json.loads(out.with_suffix(".json").read_text())["runs"] == [str(tmp_path / "s0"), str(tmp_path / "s1")]
    assert ablation_cmd.main(["--stage", "bad"]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "error: --stage 'bad': expected LABEL=AGENT@RUN[,RUN...] (e.g. '+ network=planner11@runs/s0,runs/s1')"]
    assert ablation_cmd.main(["--stage", f"x=net@{tmp_path / 'nowhere'}"]) == 2
    assert capsys.readouterr().err.strip() == f"error: {tmp_path / 'nowhere'}: no such run folder or results.json"


def test_front_door():
    assert jaxnav.ablation_table is ablation_table and jaxnav.Stage is Stage
