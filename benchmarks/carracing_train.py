"""Training speed and peak memory of bc-gail on CarRacingFast-v0, per CNN size.

Runs ``bcgail train --algo bc-gail --env CarRacingFast-v0 --cnn SIZE`` for a few
iterations at the env's defaults (the authors' 8 envs x 128 steps, 4 PPO epochs, 5
discriminator epochs of 32-pair minibatches, 20 expert trajectories), each in its own
process, and prints for each size:

- env steps/s end to end: the run's env steps over the loop's wall time (rollouts,
  discriminator, rewards, PPO with the BC term, checkpoints), first iteration included;
- the median of the per-iteration ``steps_per_s`` column from the second iteration on
  (the first also pools the expert frames once for the discriminator);
- the seconds of each part (collect, reward, update) per iteration, medians;
- steps per second of the process's own CPU time over the iterations after the first
  (read from ``/proc`` as each metrics row appears): on a shared, busy box the wall-clock
  rates fall with the load, this one much less;
- the process's peak resident memory (``wait4``'s ``ru_maxrss``), evaluation included.

Usage: ``python benchmarks/carracing_train.py [--sizes small authors] [--iterations 3]
[--set KEY=VALUE ...]`` (``--set`` is passed on to ``bcgail train``, e.g.
``--set disc_batch=128``).
The evaluation after training is cut to one episode (it is not part of the timings).
"""

from __future__ import annotations

import argparse
import csv
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TICKS = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` so far."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS  # utime, stime: fields 14 and 15


def rows_logged(path: Path) -> int:
    """Iteration rows in ``metrics.csv`` so far (0 before it exists)."""
    try:
        with open(path) as f:
            return max(0, sum(1 for _ in f) - 1)
    except FileNotFoundError:
        return 0


def run_one(size: str, iterations: int, out: Path, settings: list[str]) -> dict[str, float]:
    """Train bc-gail with ``--cnn size`` (and ``--set`` each of ``settings``) for
    ``iterations`` iterations into ``out``; return its timings and peak memory."""
    steps = iterations * 8 * 128  # the env's defaults: 8 envs x 128 steps per iteration
    cmd = [sys.executable, "-m", "bcgail", "train", "--algo", "bc-gail",
           "--env", "CarRacingFast-v0", "--cnn", size, "--steps", str(steps),
           "--lr-horizon", "1000000", "--eval-episodes", "1", "--no-tensorboard",
           "--quiet", "--out", str(out)]
    for setting in settings:
        cmd += ["--set", setting]
    with tempfile.TemporaryFile("w+") as log_file:
        proc = subprocess.Popen(cmd, stdout=log_file, stderr=subprocess.STDOUT, text=True)
        # CPU time at the moment each iteration's row appears (polled; 20 ms is well under
        # an iteration's seconds).
        cpu_at: dict[int, float] = {}
        while True:
            # wait4 (not poll) reaps it with its own rusage: this child's peak memory,
            # not the maximum over every child so far.
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            n = rows_logged(out / "metrics.csv")
            if n and n not in cpu_at:
                try:
                    cpu_at[n] = cpu_seconds(proc.pid)
                except (FileNotFoundError, ProcessLookupError):
                    pass  # it is ending; wait4 reaps it next
            time.sleep(0.02)
        log_file.seek(0)
        log = log_file.read()
    code = os.waitstatus_to_exitcode(status)
    if code != 0:
        raise SystemExit(f"error: {' '.join(cmd)} failed ({code}):\n{log}")
    with open(out / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    later = rows[1:] or rows

    def median(key: str) -> float:
        return statistics.median(float(r[key]) for r in later)

    first, last = min(cpu_at), max(cpu_at)
    steps = float(rows[last - 1]["env_steps"]) - float(rows[first - 1]["env_steps"])
    cpu_rate = steps / (cpu_at[last] - cpu_at[first]) if last > first else float("nan")
    return {"env_steps": float(rows[-1]["env_steps"]), "per_cpu_s": cpu_rate,
            "end_to_end": float(rows[-1]["env_steps"]) / float(rows[-1]["wall_time"]),
            "per_iteration": median("steps_per_s"), "collect_s": median("time_collect"),
            "reward_s": median("time_reward"), "update_s": median("time_update"),
            "peak_rss_gb": usage.ru_maxrss / 1024 ** 2}  # ru_maxrss is in KiB on Linux


def main() -> None:
    """Run each size and print one line per size."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", nargs="+", default=["small", "authors"],
                        choices=["small", "authors"])
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="passed on to bcgail train (repeatable)")
    args = parser.parse_args()
    if args.iterations < 1:
        raise SystemExit("error: --iterations must be positive")
    print(f"bc-gail on CarRacingFast-v0, {args.iterations} iterations of 8 envs x 128 steps, "
          f"{os.cpu_count()} cores" + (f", --set {' '.join(args.set)}" if args.set else ""))
    for size in args.sizes:
        with tempfile.TemporaryDirectory() as tmp:
            r = run_one(size, args.iterations, Path(tmp) / "run", args.set)
        print(f"--cnn {size:7s}: {r['end_to_end']:6.1f} env steps/s end to end "
              f"({r['env_steps']:.0f} steps), {r['per_iteration']:6.1f} per iteration after "
              f"the first, {r['per_cpu_s']:6.1f} per CPU second (collect "
              f"{r['collect_s']:.2f} s, reward {r['reward_s']:.2f} s, "
              f"update {r['update_s']:.2f} s), peak memory {r['peak_rss_gb']:.2f} GB",
              flush=True)


if __name__ == "__main__":
    main()
