"""Running a suite: one process per run, a few at a time, locally or on a Ray cluster.

Resumable by construction: a run whose directory holds ``final.json`` is done and
skipped; any other run is started again, and ``bcgail train``'s own checkpoint resume
continues it from its last iteration. A failed run keeps its log
(``OUT/logs/<env>/<method>/seed<k>.log``) and does not stop the others.

One runner per suite directory (it holds ``OUT/.lock``), one process per run (each run
holds its own directory's lock). A local runner's children die with it, SIGKILL
included (Linux: ``PR_SET_PDEATHSIG``); a run whose lock another process still holds is
watched until that process ends, never started a second time.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from bcgail.utils.atomic import write_json_atomic
from bcgail.config import TrainConfig
from bcgail.errors import UserError, install_hint
from bcgail.pipeline.extend import suite_counterpart
from bcgail.utils.locks import is_locked, lock_dir, release_dir
from bcgail.metrics import read_metrics
from bcgail.pipeline.suite import RunSpec, Suite

QUEUED, RUNNING, DONE, FAILED = "queued", "running", "done", "failed"

# Set by the local runner in each child's environment: the pid the child must die with.
RUNNER_PID = "BCGAIL_RUNNER_PID"
_PR_SET_PDEATHSIG = 1  # from <linux/prctl.h>


@dataclass
class RunState:
    """Where one run stands."""

    spec: RunSpec
    out: Path
    log: Path
    status: str = QUEUED
    returncode: int | None = None
    started: float | None = None
    # The finished shorter run this one goes on from (``bcgail run --continue-from``).
    continue_from: Path | None = None

    def progress(self) -> float:
        """Fraction of the run's env steps done, from its ``metrics.csv``."""
        if self.status == DONE:
            return 1.0
        path = self.out / "metrics.csv"
        try:
            # (read_metrics: not a line the run is appending as this reads)
            rows = read_metrics(path)
            last = rows[-1] if rows else None
            if last is None or not last.get("env_steps"):
                return 0.0
            return min(1.0, int(float(last["env_steps"])) / self.spec.config.steps)
        except (OSError, ValueError, csv.Error):
            return 0.0


def child_command(config_path: Path, out: Path, continue_from: Path | None = None
                  ) -> list[str]:
    """The command that runs one configured run (this interpreter, this package)."""
    command = [sys.executable, "-m", "bcgail.pipeline.runner", str(config_path), str(out)]
    return command + ([str(continue_from)] if continue_from is not None else [])


def prepare_states(suite: Suite, out: Path) -> list[RunState]:
    """Write each run's config under ``OUT/.suite/`` and mark finished runs done."""
    states = []
    for spec in suite.runs:
        run_dir = out / spec.key
        state = RunState(spec, run_dir, out / "logs" / f"{spec.key}.log")
        if (run_dir / "final.json").is_file():
            state.status = DONE
        states.append(state)
    return states


def config_file(out: Path, spec: RunSpec) -> Path:
    """Where the runner keeps a run's config (outside the run's own directory)."""
    return out / ".suite" / f"{spec.key}.json"


def check_saved_configs(states: list[RunState], out: Path) -> None:
    """Refuse, with :class:`UserError`, an unfinished run whose config the suite has
    changed since the runner wrote it under ``OUT/.suite/`` (rerunning it from scratch
    would lose its work silently). Settings added to bcgail since then count only if the
    suite sets them off their default (:meth:`TrainConfig.differences`), so a suite
    started by an older bcgail resumes under a newer one."""
    for st in states:
        path = config_file(out, st.spec)
        if st.status == DONE or not path.is_file():
            continue
        differ = st.spec.config.differences(json.loads(path.read_text()))
        if differ:
            raise UserError(f"{out}: the suite's config for {st.spec.key} differs from the "
                            f"one it was started with ({', '.join(differ)}); restore the "
                            "suite or pass a new --out")


def _log_start(log: TextIO, suffix: str = "") -> None:
    """Mark the start of an attempt in a run's log (resumed runs have several)."""
    log.write(f"--- start {time.strftime('%Y-%m-%d %H:%M:%S')}{suffix}\n")
    log.flush()


def _launch_local(state: RunState, out: Path) -> subprocess.Popen:
    cfg_path = config_file(out, state.spec)
    state.log.parent.mkdir(parents=True, exist_ok=True)
    log = open(state.log, "a")  # appended: a resumed run keeps the earlier attempts' log
    _log_start(log)
    env = {**os.environ, "PYTHONUNBUFFERED": "1", RUNNER_PID: str(os.getpid())}
    proc = subprocess.Popen(child_command(cfg_path, state.out, state.continue_from), stdout=log,
                            stderr=subprocess.STDOUT, env=env)
    log.close()
    return proc


class LiveView:
    """Progress of every run: redrawn in place on a terminal, one line per change otherwise."""

    def __init__(self, stream: TextIO, total: int, interval: float = 2.0) -> None:
        self.stream, self.total, self.interval = stream, total, interval
        self.tty = stream.isatty()
        self._last = 0.0
        self._lines = 0
        self._seen: dict[str, str] = {}

    def update(self, states: list[RunState], force: bool = False) -> None:
        """Show the current state (at most every ``interval`` seconds unless ``force``)."""
        counts = {s: sum(r.status == s for r in states) for s in (DONE, RUNNING, QUEUED, FAILED)}
        summary = (f"{counts[DONE]}/{self.total} done, {counts[RUNNING]} running, "
                   f"{counts[QUEUED]} queued, {counts[FAILED]} failed")
        if not self.tty:
            for r in states:
                if self._seen.get(r.spec.key) != r.status:
                    self._seen[r.spec.key] = r.status
                    if r.status != QUEUED:
                        self.stream.write(f"[{r.status}] {r.spec.key}  ({summary})\n")
            self.stream.flush()
            return
        now = time.monotonic()
        if not force and now - self._last < self.interval:
            return
        self._last = now
        lines = [summary]
        for r in states:
            if r.status == RUNNING:
                elapsed = time.monotonic() - (r.started or now)
                lines.append(f"  running {r.spec.key:<44} {100 * r.progress():5.1f} %  "
                             f"{elapsed:6.0f} s")
            elif r.status == FAILED:
                lines.append(f"  FAILED  {r.spec.key:<44} see {r.log}")
        if self._lines:
            self.stream.write(f"\x1b[{self._lines}F\x1b[J")  # back up and clear
        self.stream.write("\n".join(lines) + "\n")
        self.stream.flush()
        self._lines = len(lines)


def run_suite(suite: Suite, out: Path, workers: int, backend: str = "local",
              address: str | None = None, stream: TextIO = sys.stderr,
              poll: float = 0.5, continue_from: Path | None = None) -> list[RunState]:
    """Run every unfinished run of ``suite`` into ``out``; return the final states.

    Holds the lock on ``out`` meanwhile: a second runner on it is refused. With
    ``continue_from`` (the ``--out`` of a shorter suite), each run not yet started goes on
    from its finished counterpart there (see :mod:`bcgail.pipeline.extend`).
    """
    lock_suite_dir(out, workers, backend, address)
    try:
        return _run_suite_locked(suite, out, workers, backend, address, stream, poll,
                                 continue_from)
    finally:
        release_dir(out)


def lock_suite_dir(out: Path, workers: int, backend: str = "local",
                   address: str | None = None) -> None:
    """Check the runner's arguments, then take the lock on ``out`` for this process.

    Done before anything is written, so a runner refused here changes nothing; taking it
    again in the same process is a no-op (see :mod:`bcgail.utils.locks`).
    """
    if workers < 1:
        raise UserError(f"--workers must be positive, got {workers}")
    if backend not in ("local", "ray"):
        raise UserError(f"unknown backend {backend!r}; choose local or ray")
    if backend == "local" and address is not None:
        raise UserError("--address applies to --backend ray only")
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out} is a file; pass a directory")
    lock_dir(out)


def listed_runs(out: Path, states: list[RunState]) -> list[str]:
    """The run keys ``OUT/.suite/suite.json`` lists: those of earlier invocations first,
    then this one's new ones. A grid run in stages (``--tasks`` / ``--methods``) into one
    directory must keep every stage in its report, not only the latest."""
    keys: list[str] = []
    meta = out / ".suite" / "suite.json"
    if meta.is_file():
        try:
            keys = [str(k) for k in json.loads(meta.read_text()).get("runs", [])]
        except (ValueError, AttributeError):
            keys = []  # a damaged file is rewritten from this invocation's runs
    return list(dict.fromkeys(keys + [s.spec.key for s in states]))


def plan_continuations(states: list[RunState], root: Path) -> tuple[int, list[str]]:
    """Point each run not yet started at its counterpart in ``root``; return how many
    will continue and the keys that start from step 0 (``root`` lacks them).

    Refuses, before anything is written, when a counterpart exists but cannot be
    continued: starting that run from 0 instead would spend the compute the user meant
    to save.
    """
    if not (root / ".suite" / "suite.json").is_file():
        raise UserError(f"--continue-from {root} holds no suite (no .suite/suite.json); pass "
                        "the --out of the shorter suite's `bcgail run`")
    fresh, problems, continued = [], [], 0
    for st in states:
        if st.status == DONE or (st.out / "config.json").is_file():
            continue  # finished, or started already (resumes as it is)
        run, problem = suite_counterpart(root, st.spec.key, st.spec.config)
        if problem is not None:
            problems.append(problem)
        elif run is None:
            fresh.append(st.spec.key)
        else:
            st.continue_from, continued = run, continued + 1
    if problems:
        more = f" (and {len(problems) - 3} more)" if len(problems) > 3 else ""
        raise UserError(f"--continue-from {root}: {'; '.join(problems[:3])}{more}")
    return continued, fresh


def _run_suite_locked(suite: Suite, out: Path, workers: int, backend: str,
                      address: str | None, stream: TextIO, poll: float,
                      continue_from: Path | None = None) -> list[RunState]:
    states = prepare_states(suite, out)
    check_saved_configs(states, out)
    if continue_from is not None:
        continued, fresh = plan_continuations(states, continue_from)
        stream.write(f"continuing {continued} runs from {continue_from}"
                     + (f"; {len(fresh)} start from step 0 (not there): {', '.join(fresh)}"
                        if fresh else "") + "\n")
    for st in states:
        write_json_atomic(config_file(out, st.spec), st.spec.config.to_dict())
    write_json_atomic(out / ".suite" / "suite.json",
                      {"name": suite.name, "description": suite.description,
                       "path": str(suite.path), "runs": listed_runs(out, states)})
    view = LiveView(stream, len(states))
    view.update(states, force=True)
    if backend == "local":
        _run_local(states, out, workers, view, poll)
    else:
        _run_ray(states, out, workers, address, view, poll)
    view.update(states, force=True)
    return states


def _stop_on_sigterm() -> None:
    """Make ``kill`` (SIGTERM) stop the runner like Ctrl-C, so its children are stopped too.

    Background jobs ignore SIGINT, so SIGTERM is how a user stops a runner started with
    ``nohup ... &``; without this the runner would die and leave its runs going.
    """
    def handler(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, handler)


def _run_local(states: list[RunState], out: Path, workers: int, view: LiveView,
               poll: float) -> None:
    _stop_on_sigterm()
    queue = [s for s in states if s.status == QUEUED]
    # proc None: the run is locked by a process this runner did not start (one left by
    # a killed runner where the kernel could not stop it); it is watched, not started twice.
    running: dict[str, tuple[RunState, subprocess.Popen | None]] = {}
    try:
        while queue or running:
            while queue and len(running) < workers:
                st = queue.pop(0)
                # A watched run keeps its worker slot: its process uses that core.
                running[st.spec.key] = (st, None if _held_elsewhere(st) else
                                        _launch_local(st, out))
                st.status, st.started = RUNNING, time.monotonic()
            for key, (st, proc) in list(running.items()):
                if proc is None:
                    if not is_locked(st.out):
                        del running[key]
                        if (st.out / "final.json").is_file():
                            st.status = DONE
                        else:  # it stopped unfinished: start it, resuming its checkpoint
                            st.status = QUEUED
                            queue.insert(0, st)
                    continue
                code = proc.poll()
                if code is not None:
                    _finish(st, code)
                    del running[key]
            view.update(states)
            time.sleep(poll)
    finally:
        # Interrupted: stop the children; rerunning the command resumes them. A watched
        # run's process is not ours to stop.
        for st, proc in running.values():
            if proc is not None:
                proc.terminate()
                proc.wait(timeout=30)
            st.status = QUEUED


def _held_elsewhere(st: RunState) -> bool:
    """Whether another process holds the run's lock; noted in the run's log if so."""
    if not is_locked(st.out):
        return False
    st.log.parent.mkdir(parents=True, exist_ok=True)
    with open(st.log, "a") as log:
        log.write(f"--- waiting {time.strftime('%Y-%m-%d %H:%M:%S')}: {st.out} is locked by "
                  "another process (a run left by an earlier runner?); not started twice\n")
    return True


def _finish(st: RunState, code: int) -> None:
    st.returncode = code
    st.status = DONE if code == 0 and (st.out / "final.json").is_file() else FAILED


def _run_ray(states: list[RunState], out: Path, workers: int, address: str | None,
             view: LiveView, poll: float) -> None:
    try:
        import ray
    except ImportError:
        raise UserError(f"--backend ray needs Ray: {install_hint('ray')}") from None
    started_here = not ray.is_initialized()
    if started_here:
        # An existing cluster by address, else a local Ray with `workers` CPUs.
        ray.init(address=address, num_cpus=None if address else workers,
                 include_dashboard=False, log_to_driver=False)
    _stop_on_sigterm()
    run_remote = ray.remote(num_cpus=1)(_ray_task)
    try:
        pending = {}
        for st in states:
            if st.status == QUEUED:
                ref = run_remote.remote(child_command(config_file(out, st.spec), st.out,
                                                      st.continue_from), str(st.log))
                pending[ref] = st
        # Ray schedules them as CPUs free up; those submitted are shown as running.
        for st in pending.values():
            st.status, st.started = RUNNING, time.monotonic()
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=poll)
            for ref in ready:
                st = pending.pop(ref)
                try:
                    code = ray.get(ref)
                except Exception as exc:  # noqa: BLE001 - a lost worker is one failed run
                    st.log.parent.mkdir(parents=True, exist_ok=True)
                    with open(st.log, "a") as f:
                        f.write(f"ray task failed: {exc}\n")
                    code = -1
                _finish(st, code)
            view.update(states)
    finally:
        if started_here:
            ray.shutdown()


def _ray_task(command: list[str], log_path: str) -> int:
    """Body of one Ray task: run the child command, logging to ``log_path``."""
    Path(log_path).parent.mkdir(parents=True, exist_ok=True)
    with open(log_path, "a") as log:
        _log_start(log, " (ray)")
        return subprocess.call(command, stdout=log, stderr=subprocess.STDOUT)


def last_lines(path: Path, n: int = 3) -> str:
    """The last ``n`` non-empty lines of a log (for failure reports)."""
    try:
        lines = [ln for ln in path.read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        return "(no log)"
    return " | ".join(lines[-n:])


def die_with_runner() -> None:
    """Make the kernel SIGKILL this run when the local runner that started it dies (Linux).

    A runner killed with SIGKILL cannot stop its children; without this they would train
    on as orphans while a rerun of the command starts the same runs again. The kill is
    safe: every checkpoint is written atomically, and the rerun resumes from it. Where
    prctl is missing the run's lock still keeps a rerun from starting it twice.
    """
    runner = os.environ.get(RUNNER_PID)
    if runner is None or not sys.platform.startswith("linux"):
        return  # started by hand or by Ray: nobody to die with
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) != 0:
            return
    except (OSError, AttributeError):
        return
    if os.getppid() != int(runner):
        # The runner died before prctl took effect, so no signal will come: stop now.
        raise UserError(f"the runner (pid {runner}) that started this run has gone; rerun "
                        "its `bcgail run` command to resume the run")


def main(argv: list[str] | None = None) -> int:
    """Child entry point: ``python -m bcgail.pipeline.runner CONFIG_JSON OUT [CONTINUE_FROM]``
    trains one run."""
    from bcgail.pipeline import training

    die_with_runner()
    args = sys.argv[1:] if argv is None else argv
    config = TrainConfig.from_dict(json.loads(Path(args[0]).read_text()))
    out = Path(args[1])
    prep = training.prepare(config, out, args[2] if len(args) > 2 else None)
    final = training.run(prep)
    print(json.dumps({k: final.get(k) for k in ("return_mean", "return_std", "env_steps",
                                                "normalized_score")}))
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
