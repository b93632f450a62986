"""Suites: the local runner (skip, resume, failures), the Ray backend, and the report."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest

from bcgail.errors import UserError
from bcgail.pipeline.runner import DONE, FAILED, run_suite
from bcgail.pipeline.suite import load_suite
from tests.conftest import assert_clean_error, bcgail

SUITE = """
name = "t"
description = "tiny"
seeds = [0, 1]
[defaults]
steps = 1024
n_envs = 2
n_steps = 256
epochs = 1
minibatches = 2
eval_episodes = 3
demos = "{demos}"
n_demos = 2
[[tasks]]
env = "CartPole-v1"
[[methods]]
name = "bc-gail"
algo = "bc-gail"
disc_warmup_iterations = 1
disc_warmup_epochs = 2
[[methods]]
name = "gail-a2c"
algo = "gail"
learner = "a2c"
"""


def write_suite(tmp_path: Path, demos: Path, extra: str = "") -> Path:
    path = tmp_path / "suite.toml"
    path.write_text(SUITE.format(demos=demos) + extra)
    return path


def finals(out: Path) -> dict[str, list[float]]:
    return {str(p.parent.relative_to(out)): json.loads(p.read_text())["returns"]
            for p in sorted(out.glob("*/*/seed*/final.json"))}


def test_local_runner_runs_skips_resumes_and_reports(tmp_path: Path,
                                                     cartpole_demos_file: Path) -> None:
    suite = load_suite(str(write_suite(tmp_path, cartpole_demos_file)))
    assert [s.key for s in suite.runs] == [
        "CartPole-v1/bc-gail/seed0", "CartPole-v1/gail-a2c/seed0",
        "CartPole-v1/bc-gail/seed1", "CartPole-v1/gail-a2c/seed1"]
    assert suite.runs[1].config.learner == "a2c" and suite.runs[1].config.epochs == 1
    out = tmp_path / "out"
    view = io.StringIO()
    states = run_suite(suite, out, workers=2, stream=view)
    assert [s.status for s in states] == [DONE] * 4
    assert "[done] CartPole-v1/gail-a2c/seed1" in view.getvalue()
    first = finals(out)
    assert len(first) == 4
    # Rerun: nothing is started again.
    logs = {p: p.read_text() for p in out.glob("logs/**/*.log")}
    again = run_suite(suite, out, workers=2, stream=io.StringIO())
    assert [s.status for s in again] == [DONE] * 4
    assert {p: p.read_text() for p in out.glob("logs/**/*.log")} == logs
    # An unfinished run (here: its final.json lost) is resumed from its checkpoint.
    (out / "CartPole-v1/bc-gail/seed1/final.json").unlink()
    run_suite(suite, out, workers=1, stream=io.StringIO())
    assert finals(out) == first
    assert (out / "logs/CartPole-v1/bc-gail/seed1.log").read_text().count("--- start") == 2
    # The report: tables and one figure per task.
    proc = bcgail("report", str(out))
    assert proc.returncode == 0, proc.stderr
    report = (out / "report.md").read_text()
    assert "| bc-gail |" in report and "| *expert* |" in report and "IQM" in report
    assert (out / "curves-CartPole-v1.png").stat().st_size > 1000


def test_a_failed_run_does_not_stop_the_others(tmp_path: Path,
                                               cartpole_demos_file: Path) -> None:
    path = write_suite(tmp_path, cartpole_demos_file).read_text()
    path = path.replace('name = "gail-a2c"\nalgo = "gail"\nlearner = "a2c"',
                        'name = "gail-a2c"\nalgo = "gail"\nlearner = "a2c"\n'
                        'demos = "/nonexistent/d.npz"')
    (tmp_path / "bad.toml").write_text(path)
    out = tmp_path / "out"
    proc = bcgail("run", str(tmp_path / "bad.toml"), "--out", str(out), "--workers", "2")
    assert proc.returncode == 1
    assert "2/4 runs done, 2 failed" in proc.stderr
    assert "failed: CartPole-v1/gail-a2c/seed0" in proc.stderr and "does not exist" in proc.stderr
    assert len(finals(out)) == 2


def test_suite_refusals(tmp_path: Path, cartpole_demos_file: Path) -> None:
    bad = write_suite(tmp_path, cartpole_demos_file, '\n[[methods]]\nname = "x"\nalgo = "nope"\n')
    with pytest.raises(UserError, match="unknown algo 'nope'"):
        load_suite(str(bad))
    bad.write_text(SUITE.format(demos="d").replace("steps = 1024", "stepz = 1024"))
    with pytest.raises(UserError, match=r"unknown settings \['stepz'\]"):
        load_suite(str(bad))
    assert_clean_error(bcgail("run", "no-such-suite", "--out", str(tmp_path / "o")),
                       "no suite file 'no-such-suite'")
    assert_clean_error(bcgail("report", str(tmp_path)), "holds no suite")
    assert not (tmp_path / "o").exists()


def test_ray_backend_matches_local(tmp_path: Path, cartpole_demos_file: Path) -> None:
    import ray  # noqa: F401 - part of the test extra; its absence must fail, not skip
    suite = load_suite(str(write_suite(tmp_path, cartpole_demos_file)))
    local, remote = tmp_path / "local", tmp_path / "ray"
    run_suite(suite, local, workers=2, stream=io.StringIO())
    states = run_suite(suite, remote, workers=2, backend="ray", stream=io.StringIO())
    assert [s.status for s in states] == [DONE] * 4
    assert finals(remote) == finals(local)
    assert "(ray)" in (remote / "logs/CartPole-v1/bc-gail/seed0.log").read_text()
    assert FAILED not in [s.status for s in states]


def test_sigterm_stops_the_runner_and_its_runs(tmp_path: Path,
                                               cartpole_demos_file: Path) -> None:
    import signal
    import subprocess
    import sys
    import time

    path = tmp_path / "long.toml"
    path.write_text(SUITE.format(demos=cartpole_demos_file).replace("steps = 1024",
                                                                    "steps = 400000"))
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "bcgail", "run", str(path), "--out",
                             str(out), "--workers", "2"], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not list(out.glob("*/*/seed*/metrics.csv")) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert list(out.glob("*/*/seed*/metrics.csv")), "no run started"
    proc.send_signal(signal.SIGTERM)  # what `kill` sends; background jobs ignore SIGINT
    proc.wait(timeout=60)
    assert proc.returncode == 130
    time.sleep(0.5)
    alive = []
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            if str(out).encode() in cmdline.read_bytes():
                alive.append(cmdline.parent.name)
        except OSError:
            pass
    assert not alive, f"runs left running: {alive}"


def test_a_grid_run_in_stages_keeps_every_stage_and_travels_as_an_archive(
        tmp_path: Path, cartpole_demos_file: Path) -> None:
    import shutil

    from bcgail.pipeline.suite import select_runs

    suite = load_suite(str(write_suite(tmp_path, cartpole_demos_file)))
    out = tmp_path / "out"
    run_suite(select_runs(suite, None, ["bc-gail"]), out, workers=2, stream=io.StringIO())
    run_suite(select_runs(suite, None, ["gail-a2c"]), out, workers=2, stream=io.StringIO())
    listed = json.loads((out / ".suite" / "suite.json").read_text())["runs"]
    assert sorted(listed) == sorted(s.key for s in suite.runs)
    archive = tmp_path / "archive"
    proc = bcgail("report", str(out), "--save-runs", str(archive))
    assert proc.returncode == 0, proc.stderr
    assert "saved 4 finished runs" in proc.stdout
    assert "| gail-a2c |" in (out / "report.md").read_text()
    kept = sorted(p.name for p in archive.rglob("*") if p.is_file() and ".suite" not in p.parts)
    assert kept == sorted(["config.json", "final.json", "metrics.npz", "policy.pt"] * 4)
    # The metrics are packed, and read back as the run's rows (timings to float32).
    from bcgail.metrics import TIMING_COLUMNS, read_metrics

    one = next(p.parent for p in archive.rglob("metrics.npz"))
    packed = read_metrics(one / "metrics.csv")
    original = read_metrics(out / one.relative_to(archive) / "metrics.csv")
    assert len(packed) == len(original) > 0
    for got, want in zip(packed, original):
        assert {k: v for k, v in got.items() if k not in TIMING_COLUMNS} == \
            {k: v for k, v in want.items() if k not in TIMING_COLUMNS}
        assert all(np.float32(float(got[k])) == np.float32(float(want[k]))
                   for k in TIMING_COLUMNS if want[k])
    # A published agent evaluates from the archive, its anchors from its final.json.
    seed_dir = next(p.parent for p in archive.rglob("policy.pt"))
    proc = bcgail("eval", str(seed_dir), "--episodes", "2", "--json")
    assert proc.returncode == 0, proc.stderr
    assert len(json.loads(proc.stdout)["returns"]) == 2
    # The archive is a suite directory: it reports, and a runner given it skips its runs.
    proc = bcgail("report", str(archive), "--out", str(tmp_path / "rebuilt"))
    assert proc.returncode == 0, proc.stderr
    assert "4 finished runs" in (tmp_path / "rebuilt" / "report.md").read_text()
    fresh = tmp_path / "fresh"
    shutil.copytree(archive, fresh)
    again = run_suite(suite, fresh, workers=1, stream=io.StringIO())
    assert [s.status for s in again] == [DONE] * 4
    assert not (fresh / "logs").exists()
    assert finals(fresh) == finals(out)
    # Two directories cannot be saved as one archive.
    assert_clean_error(bcgail("report", str(out), str(fresh), "--save-runs",
                              str(tmp_path / "x")), "one DIR")
