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
- the process's peak resident memory (``wait4``'s ``ru_maxrss``), evaluation included.

Usage: ``python benchmarks/carracing_train.py [--sizes small authors] [--iterations 3]``.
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
from pathlib import Path


def run_one(size: str, iterations: int, out: Path) -> dict[str, float]:
    """Train bc-gail with ``--cnn size`` for ``iterations`` iterations into ``out``;
    return its timings and peak memory."""
    steps = iterations * 8 * 128  # the env's defaults: 8 envs x 128 steps per iteration
    cmd = [sys.executable, "-m", "bcgail", "train", "--algo", "bc-gail",
           "--env", "CarRacingFast-v0", "--cnn", size, "--steps", str(steps),
           "--lr-horizon", "1000000", "--eval-episodes", "1", "--no-tensorboard",
           "--quiet", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert proc.stdout is not None
    log = proc.stdout.read()
    # wait4 gives this child's own peak memory (not the maximum over earlier children).
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(f"error: {' '.join(cmd)} failed ({proc.returncode}):\n{log}")
    with open(out / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    later = rows[1:] or rows

    def median(key: str) -> float:
        return statistics.median(float(r[key]) for r in later)

    return {"env_steps": float(rows[-1]["env_steps"]),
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
    args = parser.parse_args()
    if args.iterations < 1:
        raise SystemExit("error: --iterations must be positive")
    print(f"bc-gail on CarRacingFast-v0, {args.iterations} iterations of 8 envs x 128 steps, "
          f"{os.cpu_count()} cores")
    for size in args.sizes:
        with tempfile.TemporaryDirectory() as tmp:
            r = run_one(size, args.iterations, Path(tmp) / "run")
        print(f"--cnn {size:7s}: {r['end_to_end']:6.1f} env steps/s end to end "
              f"({r['env_steps']:.0f} steps), {r['per_iteration']:6.1f} per iteration after "
              f"the first (collect {r['collect_s']:.2f} s, reward {r['reward_s']:.2f} s, "
              f"update {r['update_s']:.2f} s), peak memory {r['peak_rss_gb']:.2f} GB",
              flush=True)


if __name__ == "__main__":
    main()
