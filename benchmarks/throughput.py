"""Throughput benchmark: environment steps per second of the training loop against the
environment's own stepping rate, on Hopper-v5 with the paper's PPO settings.

Each measurement runs in a fresh subprocess (so peak memory is per contender and one
contender's caches do not help the next), and the contenders alternate within every
repeat, so a noisy shared machine slows them alike. Usage:

    python benchmarks/throughput.py [--iterations 12] [--repeats 3] [--envs 1,8,16]

It prints, per contender, the median and spread of env steps/s over the repeats, the
ratio to the env-only rate, a breakdown of one iteration, and the peak resident memory.
The imitation library's GAIL (the `benchmarks/anchors/` script, run from its own virtual
environment) is measured too when that environment exists; otherwise the output says so.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ANCHOR_PYTHON = Path(__file__).parent / "anchors" / ".venv" / "bin" / "python"
ANCHOR_SCRIPT = Path(__file__).parent / "anchors" / "imitation_gail.py"


def measure_env_only(n_envs: int, steps: int, workers: int, lean: bool = True) -> dict:
    """Step ``n_envs`` Hopper-v5 copies with random actions, as the training loop does
    (``lean=False``: through gymnasium's own ``SyncVectorEnv`` instead)."""
    import numpy as np

    from bcgail.envs import make_vec_env

    envs = make_vec_env("Hopper-v5", n_envs, seed=0, workers=workers, lean=lean)
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    low, high = envs.single_action_space.low, envs.single_action_space.high
    start = time.perf_counter()
    for _ in range(steps // n_envs):
        envs.step(rng.uniform(low, high, size=(n_envs, len(low))).astype(np.float32))
    elapsed = time.perf_counter() - start
    envs.close()
    return {"steps_per_s": (steps // n_envs) * n_envs / elapsed}


def measure_training(algo: str, n_envs: int, iterations: int, workers: int) -> dict:
    """Run ``iterations`` iterations of ``algo`` end to end (updates, logging, checkpoints)."""
    import tempfile

    from bcgail.pipeline import training
    from bcgail.config import TrainConfig

    n_steps = 16384 // n_envs
    with tempfile.TemporaryDirectory() as d:
        config = TrainConfig(algo=algo, env="Hopper-v5", n_envs=n_envs, n_steps=n_steps,
                             steps=iterations * n_envs * n_steps, eval_episodes=1,
                             env_workers=workers)
        rows: list[dict] = []
        start = time.perf_counter()
        training.run(training.prepare(config, Path(d) / "run"), rows.append, tensorboard=False)
        loop_time = sum(r["time_collect"] + r["time_reward"] + r["time_update"] for r in rows)
        total = time.perf_counter() - start
    steps = sum(16384 for _ in rows)
    breakdown = {k: statistics.median(r[k] for r in rows[-3:])
                 for k in ("time_collect", "time_reward", "time_update")}
    warm = {k: statistics.median(r[k] for r in rows[:min(3, len(rows))])
            for k in ("time_collect", "time_reward", "time_update")}
    return {"steps_per_s": steps / (rows[-1]["wall_time"]),
            "loop_steps_per_s": steps / loop_time,
            "steady_steps_per_s": 16384 / sum(breakdown.values()),
            "steady": breakdown, "warmup": warm, "total_s": total,
            "overhead_s": rows[-1]["wall_time"] - loop_time}


def child(kind: str, algo: str, n_envs: int, iterations: int, workers: int) -> None:
    """Entry point of one measurement subprocess: prints one JSON line."""
    import torch

    torch.set_num_threads(1)
    if kind in ("env", "env-gym"):
        out = measure_env_only(n_envs, iterations * 16384, workers, lean=kind == "env")
    else:
        out = measure_training(algo, n_envs, iterations, workers)
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(out))


def spawn(args: list[str], python: str = sys.executable) -> dict:
    proc = subprocess.run([python, *args], capture_output=True, text=True, timeout=3600)
    if proc.returncode != 0:
        raise RuntimeError(f"benchmark child failed: {proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--iterations", type=int, default=12,
                        help="iterations per training measurement (>= 11 covers the "
                             "discriminator warm-up and steady state)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--envs", default="1,8,16", help="env counts for the scaling table")
    parser.add_argument("--child", nargs=5,
                        metavar=("KIND", "ALGO", "N_ENVS", "ITERS", "WORKERS"),
                        help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        kind, algo, n_envs, iters, workers = args.child
        child(kind, algo, int(n_envs), int(iters), int(workers))
        return

    me = [str(Path(__file__).resolve())]
    contenders = [("env-only", ["env", "-", "8"]), ("ppo", ["train", "ppo", "8"]),
                  ("gail", ["train", "gail", "8"]), ("bc-gail", ["train", "bc-gail", "8"]),
                  ("env-only 1w", ["env", "-", "8"]), ("bc-gail 1w", ["train", "bc-gail", "8"]),
                  ("env-only gym", ["env-gym", "-", "8"])]
    results: dict[str, list[dict]] = {name: [] for name, _ in contenders}
    anchor = ANCHOR_PYTHON.exists()
    if anchor:
        results["imitation GAIL"] = []
    for rep in range(args.repeats):
        for name, spec in contenders:
            iters = args.iterations if spec[0] == "train" else 2
            workers = "1" if name.endswith("1w") else "0"
            results[name].append(spawn([*me, "--child", *spec, str(iters), workers]))
            print(f"repeat {rep + 1}/{args.repeats} {name}: "
                  f"{results[name][-1]['steps_per_s']:.0f} steps/s", file=sys.stderr)
        if anchor:
            results["imitation GAIL"].append(spawn(
                [str(ANCHOR_SCRIPT), "--iterations", str(args.iterations)], str(ANCHOR_PYTHON)))

    def med(name: str, key: str = "steps_per_s") -> float:
        return statistics.median(r[key] for r in results[name])

    env_rate = med("env-only")
    imit = med("imitation GAIL") if anchor else None
    print("'1w': half the envs stepped in a worker process while this one steps the other "
          "half (--env-workers 1); 'gym': gymnasium's SyncVectorEnv instead of our lean "
          "vector env")
    print(f"Hopper-v5, 8 envs x 2048 steps per iteration, {args.iterations} iterations per "
          f"training run, {args.repeats} repeats (median [min, max])")
    print(f"{'contender':<16}{'steps/s':>9}{'min':>8}{'max':>8}{'/env-only':>11}"
          f"{'/imitation':>12}{'peak MB':>9}")
    for name in results:
        rates = [r["steps_per_s"] for r in results[name]]
        ratio_imit = f"{med(name) / imit:.2f}x" if imit else "n/a"
        print(f"{name:<16}{med(name):>9.0f}{min(rates):>8.0f}{max(rates):>8.0f}"
              f"{med(name) / env_rate:>10.2f}x{ratio_imit:>12}{med(name, 'peak_rss_mb'):>9.0f}")
    if not anchor:
        print(f"imitation GAIL: not measured ({ANCHOR_PYTHON} does not exist; see "
              "benchmarks/anchors/README.md)")
    print("\nOne iteration (16384 steps), seconds: warm-up (first iterations) / steady (last)")
    for name in ("ppo", "gail", "bc-gail", "bc-gail 1w"):
        w = {k: statistics.median(r["warmup"][k] for r in results[name]) for k in
             ("time_collect", "time_reward", "time_update")}
        st = {k: statistics.median(r["steady"][k] for r in results[name]) for k in w}
        print(f"{name:<11} collect {w['time_collect']:.2f} / {st['time_collect']:.2f}   "
              f"reward+discriminator {w['time_reward']:.2f} / {st['time_reward']:.2f}   "
              f"policy update {w['time_update']:.2f} / {st['time_update']:.2f}   "
              f"logging+checkpoints {med(name, 'overhead_s') / args.iterations:.3f}")
    bc = statistics.median(r["steady"]["time_update"] for r in results["bc-gail"]) - \
        statistics.median(r["steady"]["time_update"] for r in results["gail"])
    print(f"BC term (bc-gail update minus gail update): {bc:.2f} s per iteration")
    print("\nScaling with the number of envs (one repeat each; 16384 steps per iteration)")
    for n in [int(x) for x in args.envs.split(",")]:
        env = spawn([*me, "--child", "env", "-", str(n), "1", "0"])
        train = spawn([*me, "--child", "train", "bc-gail", str(n), "3", "0"])
        print(f"{n:>3} envs: env-only {env['steps_per_s']:.0f} steps/s, bc-gail "
              f"{train['steps_per_s']:.0f} steps/s (warm-up iterations)")


if __name__ == "__main__":
    main()
