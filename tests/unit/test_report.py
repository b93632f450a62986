"""Pieces of `bcgail report`: the comparison with the paper's Table 1, pooling suites."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from bcgail.errors import UserError
from bcgail.paper import paper_normalised
from bcgail.pipeline.reporting import (RunResult, area_under_curve, collect_results, first_reach,
                           paper_section)


def test_paper_scores_use_the_papers_own_anchors() -> None:
    # Hopper, "Ours": (3554 - 15) / (3593 - 15).
    assert paper_normalised("Hopper-v5", "bc-gail") == pytest.approx(3539 / 3578)
    assert paper_normalised("Reacher-v5", "bc") == pytest.approx((-86.7 + 136.7) / (-3.92 + 136.7))
    assert paper_normalised("CartPole-v1", "bc-gail") is None
    assert paper_normalised("Hopper-v5", "reinforce") is None


def test_paper_section_sets_our_scores_beside_theirs() -> None:
    def run(method: str, seed: int, ret: float) -> RunResult:
        return RunResult("Hopper-v5", method, seed, [ret, ret], 3000.0, 0.0,
                         np.array([1, 2]), np.array([0.0, 1.0]), 2)

    results = [run("bc-gail", 0, 1500.0), run("bc-gail", 1, 2100.0), run("mine", 0, 30.0)]
    lines = paper_section(results, ["Hopper-v5"], ["bc-gail", "mine"])
    row = next(line for line in lines if line.startswith("| bc-gail"))
    # mean of 0.5 and 0.7 against 3539 / 3578; * = no untrained-policy anchor, the
    # uniform one was used
    assert row == "| bc-gail | 0.60* / 0.99 |"
    # The raw table: our pooled mean (1500, 1500, 2100, 2100) beside the paper's 3554.
    assert [line for line in lines if line.startswith("| bc-gail")][1] == \
        "| bc-gail | 1800.0 / 3554.0 |"
    assert "| *expert (mean actions)* | 3000.0 / 3593.0 |" in lines
    assert not any("sampled actions" in line for line in lines)  # no such anchor here
    assert not any(line.startswith("| mine") for line in lines)  # not in the paper
    # With the untrained-policy anchor (the paper's definition of random) ours uses it:
    # (1500 - (-600)) / (3000 - (-600)) = 0.583, (2100 + 600) / 3600 = 0.75.
    for r in results:
        r.random_gaussian = -600.0
    lines = paper_section(results, ["Hopper-v5"], ["bc-gail"])
    assert next(line for line in lines if line.startswith("| bc-gail")) == \
        "| bc-gail | 0.67 / 0.99 |"
    # With the expert's sampled-action return (2400) the headline table uses it first:
    # (1500 + 600) / 3000 = 0.7, (2100 + 600) / 3000 = 0.9; the mean-action one follows.
    for r in results:
        r.expert_sampled = 2400.0
    lines = paper_section(results, ["Hopper-v5"], ["bc-gail"])
    rows = [line for line in lines if line.startswith("| bc-gail")]
    assert rows[:2] == ["| bc-gail | 0.80 / 0.99 |", "| bc-gail | 0.67 / 0.99 |"]
    assert "| *expert (sampled actions)* | 2400.0 / 3593.0 |" in lines
    cartpole = [RunResult("CartPole-v1", "gail", 0, [1.0], 2.0, 0.0, np.array([1]),
                          np.array([1.0]), 1)]
    assert paper_section(cartpole, ["CartPole-v1"], ["gail"]) == []


def _suite_dir(root: Path, name: str, runs: dict[str, float | None]) -> Path:
    """A suite directory as `bcgail run` leaves it: finished runs (a return) or not (None)."""
    (root / ".suite").mkdir(parents=True)
    (root / ".suite" / "suite.json").write_text(json.dumps(
        {"name": name, "description": f"{name} runs", "runs": list(runs)}))
    for key, ret in runs.items():
        run = root / key
        run.mkdir(parents=True)
        if ret is None:
            continue
        (run / "final.json").write_text(json.dumps(
            {"returns": [ret, ret + 2.0], "expert_return": 100.0, "random_return": 0.0}))
        (run / "config.json").write_text(json.dumps({"steps": 4}))
        (run / "metrics.csv").write_text(
            "iteration,env_steps,episode_return,episodes\n"
            f"0,2,{ret / 2},3\n1,4,{ret},3\n")
    return root


def test_reports_pool_directories_and_keep_the_named_tasks_and_methods(tmp_path: Path) -> None:
    ablation = _suite_dir(tmp_path / "abl", "abl", {
        "Hopper-v5/frozen/seed0": 40.0, "Hopper-v5/frozen/seed1": 60.0,
        "Hopper-v5/frozen/seed2": None})
    baselines = _suite_dir(tmp_path / "lite", "lite", {
        "Hopper-v5/bc/seed0": 20.0, "Hopper-v5/gail/seed0": 10.0,
        "Ant-v5/bc/seed0": 5.0, "Ant-v5/gail/seed1": None})
    metas, results, missing, tasks, methods = collect_results(
        [ablation, baselines], ["Hopper-v5"], ["gail", "frozen", "bc"])
    assert [m["name"] for m in metas] == ["abl", "lite"]
    assert tasks == ["Hopper-v5"] and methods == ["gail", "frozen", "bc"]
    assert sorted((r.method, r.seed) for r in results) == [
        ("bc", 0), ("frozen", 0), ("frozen", 1), ("gail", 0)]
    assert missing == ["Hopper-v5/frozen/seed2"]  # Ant's unfinished run is not ours
    frozen = sorted((r for r in results if r.method == "frozen"), key=lambda r: r.seed)
    assert [float(r.normalise(np.mean(r.returns))) for r in frozen] == [0.41, 0.61]


def test_report_filters_refuse_unknown_names_and_double_runs(tmp_path: Path) -> None:
    one = _suite_dir(tmp_path / "one", "one", {"Hopper-v5/bc/seed0": 20.0})
    two = _suite_dir(tmp_path / "two", "two", {"Hopper-v5/bc/seed0": 30.0,
                                                "Hopper-v5/gail/seed0": 30.0})
    with pytest.raises(UserError, match="no runs of method sail; the directories have: bc"):
        collect_results([one], methods=["bc", "sail"])
    with pytest.raises(UserError, match="no runs of task Ant-v5"):
        collect_results([one], tasks=["Ant-v5"])
    with pytest.raises(UserError, match="Hopper-v5/bc/seed0 is in more than one directory"):
        collect_results([one, two])
    # Keeping the method only one directory has makes the pair reportable.
    results = collect_results([one, two], methods=["gail"])[1]
    assert [(r.method, r.returns) for r in results] == [("gail", [30.0, 32.0])]


def test_report_command_pools_two_suites(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                         ) -> None:
    from bcgail.cli import main

    abl = _suite_dir(tmp_path / "abl", "abl", {"Hopper-v5/frozen/seed0": 40.0})
    lite = _suite_dir(tmp_path / "lite", "lite", {"Hopper-v5/bc/seed0": 20.0,
                                                  "Ant-v5/bc/seed0": 5.0})
    (lite / "Hopper-v5/bc/seed0/metrics.csv").write_text(  # offline BC: a level line
        "iteration,env_steps,episode_return,episodes\n0,0,,\n")
    out = tmp_path / "report"
    assert main(["report", str(abl), str(lite), "--methods", "sail", "--out", str(out)]) == 2
    assert capsys.readouterr().err.startswith("error: no runs of method sail")
    assert not out.exists()  # refused before anything is written
    assert main(["report", str(abl), str(lite), "--tasks", "Hopper-v5", "--out", str(out)]) == 0
    report = (out / "report.md").read_text()
    assert report.startswith("# abl + lite")
    assert "| frozen | 41.0 +- 1.0 (1) |" in report and "| bc | 21.0 +- 1.0 (1) |" in report
    assert "Ant-v5" not in report
    assert (out / "curves-Hopper-v5.png").is_file()


def test_unfinished_tasks_are_listed_and_offline_bc_has_no_curve(tmp_path: Path) -> None:
    lite = _suite_dir(tmp_path / "lite", "lite", {"Hopper-v5/bc/seed0": 20.0,
                                                  "Walker2d-v5/bc/seed0": None})
    (lite / "Hopper-v5/bc/seed0/metrics.csv").write_text(  # BC: epochs, no env steps
        "iteration,env_steps,episode_return,episodes\n0,0,,\n1,0,,\n")
    _, results, missing, tasks, _ = collect_results([lite])
    assert missing == ["Walker2d-v5/bc/seed0"] and tasks == ["Hopper-v5"]
    assert not results[0].trains_in_env
    assert np.isnan(area_under_curve(results[0], 5)) and first_reach(results[0], 5) is None


def test_iqm_intervals_are_reproducible() -> None:
    from bcgail.pipeline.reporting import iqm_intervals

    scores = {"a": np.random.default_rng(0).random((3, 5)), "b": np.full((3, 5), 0.5)}
    first, again = iqm_intervals(scores, reps=200), iqm_intervals(scores, reps=200)
    assert first == again
    assert first["b"] == (0.5, 0.5, 0.5)
    low, high = first["a"][1], first["a"][2]
    assert low < first["a"][0] < high


def test_method_colours_are_fixed_and_red_is_reds() -> None:
    from bcgail.pipeline.reporting import METHOD_COLOURS, method_colour, steps_label

    assert method_colour("red") == "#d62728" and method_colour("gail") != "#d62728"
    assert method_colour("bc-gail") == METHOD_COLOURS["bc-gail"] == "#0033cc"
    # A suite's own label gets the same colour in every report, and never RED's.
    assert method_colour("trained-alpha-0.5") == method_colour("trained-alpha-0.5")
    assert method_colour("trained-alpha-0.5") not in METHOD_COLOURS.values()
    assert [steps_label(x) for x in (0, 500, 100_000, 1_000_000, 1_500_000)] == \
        ["0", "500", "100k", "1M", "1.5M"]


def test_a_task_whose_budgets_differ_widely_gets_a_log_steps_axis() -> None:
    from bcgail.pipeline.reporting import steps_scale

    # The grid's 12x12: REINFORCE's 30M steps beside the imitation methods' 2M.
    assert steps_scale([2_000_896, 2_000_896, 30_001_152]) == "log"
    assert steps_scale([2_000_896, 8_000_000]) == "linear"  # 4x: still readable
    assert steps_scale([1_000_000, 1_000_000]) == "linear"
    assert steps_scale([]) == "linear"


def test_report_writes_png_figures_and_profiles_and_svg_on_request(tmp_path: Path) -> None:
    from bcgail.pipeline.reporting import write_report

    runs = {"Hopper-v5/gail/seed0": 40.0, "Hopper-v5/gail/seed1": 60.0,
            "Hopper-v5/bc-gail/seed0": 80.0}
    root = _suite_dir(tmp_path / "s", "s", runs)
    report = write_report(root, per_seed=True)
    names = {p.name for p in root.iterdir()}
    assert {"curves-Hopper-v5.png", "profiles.png"} <= names
    assert not any(n.endswith(".svg") for n in names)
    vector = _suite_dir(tmp_path / "v", "v", runs)
    write_report(vector, svg=True)
    assert {"curves-Hopper-v5.svg", "profiles.svg"} <= {p.name for p in vector.iterdir()}
    text = report.read_text()
    assert "thin lines: each seed; thick: their mean" in text
    assert "![profiles](profiles.png)" in text


def test_the_report_names_the_commits_its_runs_used() -> None:
    from bcgail.pipeline.reporting import commits_line, run_commit

    clean = {"provenance": {"git_commit": "ca1a40d287e7aa", "git_dirty": False}}
    dirty = {"provenance": {"git_commit": "e76823460b6d11", "git_dirty": True}}
    assert run_commit(clean) == "ca1a40d"
    assert run_commit(dirty) == "e768234+dirty"
    assert run_commit({}) is None and run_commit({"provenance": {"git_commit": None}}) is None

    def run(commit: str | None) -> RunResult:
        return RunResult("Hopper-v5", "gail", 0, [1.0], 2.0, 0.0, np.array([1]),
                         np.array([1.0]), 1, commit=commit)

    line = commits_line([run("ca1a40d"), run("ca1a40d"), run("e768234+dirty"), run(None)])
    assert line == "Code: ca1a40d (2 runs), e768234+dirty (1 run), unrecorded (1 run)."


def test_steps_to_reach_gails_final_score_and_the_ratio() -> None:
    from bcgail.pipeline.reporting import gail_reference_section

    steps = np.arange(1, 11) * 100

    def run(method: str, seed: int, curve: list[float], final: float) -> RunResult:
        return RunResult("T", method, seed, [final], 10.0, 0.0, steps,
                         np.array(curve, dtype=float), 1000)

    gail_curve = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
    fast = [0, 5, 9, 9, 9, 9, 9, 9, 9, 9]
    results = [run("gail", 0, gail_curve, 8.0), run("gail", 1, gail_curve, 8.0),
               run("bc-gail", 0, fast, 9.0), run("slow", 0, [0.0] * 10, 1.0)]
    lines = gail_reference_section(results, ["T"], ["gail", "bc-gail", "slow"], window=1)
    rows = {line.split(" |")[0][2:]: line for line in lines if line.startswith("| ")}
    assert "T (level 8.0)" in rows["method"]
    # gail first reaches 8 at its 9th point (900 steps); bc-gail at its 3rd (300): 3.0x.
    assert rows["gail"] == "| gail | 900 (2/2), 1.0x |"
    assert rows["bc-gail"] == "| bc-gail | 300 (1/1), 3.0x |"
    assert rows["slow"] == "| slow | never (0/1) |"
    assert gail_reference_section(results, ["T"], ["bc-gail"], 1, reference="red") == []
    assert not any("Not a test" in line for line in lines)  # level 0.8 of the expert
    # A reference whose final score is next to the random policy's is flagged.
    weak = [run("gail", 0, [0.0] * 10, 0.5), run("bc-gail", 0, fast, 9.0)]
    flagged = gail_reference_section(weak, ["T"], ["gail", "bc-gail"], window=1)
    assert any(line.startswith("Not a test of sample efficiency") and "T (0.05)" in line
               for line in flagged)
