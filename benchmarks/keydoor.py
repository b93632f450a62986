"""Key-Door throughput: env-only steps/s for one env and for batches of envs, the A*
expert's speed, and end-to-end training steps/s of the grid's methods.

    python benchmarks/keydoor.py [--size 12] [--steps 200000] [--train-steps 131072]
                                 [--methods reinforce,gail,bc-gail,bc-gail/hsp]

Env-only rates use random actions; "gym.make" is the registered single env through
gymnasium's wrappers, "batched N" is :class:`KeyDoorVectorEnv` with N envs in one NumPy
step (auto-reset included). Training runs use the grid's defaults; ``METHOD/hsp`` runs
the method under the reference learner preset (``preset="hsp"``: one update per 8,192
steps). Each training run is printed beside the env-only rate of the same number of
batched envs, measured just before it (the machine's load changes over a run, so the
ratio is the number to compare between machines). "training" counts the whole run,
"steady" its second half (without the first iteration's one-off costs: loading the
compiled loops, forking a parallel critic). ``/KEY=VALUE`` sets any config field, e.g.
``bc-gail/disc_reward_timing=before/parallel_critic=true`` for the critic in a second
process.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch


def single_env_rate(size: int, steps: int) -> float:
    """Steps/s of one env through ``gym.make``."""
    env = gym.make("KeyDoor-v0", size=size)
    env.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, 6, steps)
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(int(a))
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def batched_rate(size: int, n: int, steps: int) -> float:
    """Steps/s of ``n`` envs stepped together."""
    from bcgail.envs.keydoor.env import KeyDoorVectorEnv

    env = KeyDoorVectorEnv(n, size)
    env.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, 6, (max(1, steps // n), n))
    start = time.perf_counter()
    for a in actions:
        env.step(a)
    return actions.size / (time.perf_counter() - start)


def expert_rate(size: int, episodes: int) -> tuple[float, float]:
    """Episodes/s and steps/s of the A* expert playing in one env."""
    from bcgail.envs.keydoor.astar import AStarExpert

    env, expert, steps = gym.make("KeyDoor-v0", size=size), AStarExpert(), 0
    start = time.perf_counter()
    for ep in range(episodes):
        obs, _ = env.reset(seed=ep)
        done = False
        while not done:
            obs, _, terminated, truncated, _ = env.step(expert(obs))
            steps += 1
            done = terminated or truncated
    elapsed = time.perf_counter() - start
    return episodes / elapsed, steps / elapsed


def training_rate(algo: str, size: int, steps: int, **overrides: object) -> dict:
    """End-to-end env steps/s of one training run (updates, logging, checkpoints)."""
    from bcgail.pipeline import training
    from bcgail.config import TrainConfig

    env = f"KeyDoor-{size}x{size}-v0"
    config = TrainConfig.for_env(env, algo=algo, steps=steps, eval_episodes=1, **overrides)
    rows: list[dict] = []
    with tempfile.TemporaryDirectory() as d:
        training.run(training.prepare(config, Path(d) / "run"), rows.append, tensorboard=False)
    steady = rows[len(rows) // 2:]
    per_iter = {k: float(np.median([r[k] for r in steady]))
                for k in ("time_collect", "time_reward", "time_update")}
    # The second half's rate: without the first iterations' one-off costs (loading the
    # compiled loops, starting a critic's process), which a long run does not notice.
    second = rows[len(rows) // 2 - 1:]
    steady_rate = ((second[-1]["env_steps"] - second[0]["env_steps"])
                   / (second[-1]["wall_time"] - second[0]["wall_time"]))
    return {"steps_per_s": rows[-1]["env_steps"] / rows[-1]["wall_time"],
            "steady_steps_per_s": steady_rate,
            "n_envs": config.n_envs, "batch": config.batch_size, **per_iter}


def _setting(part: str) -> tuple[str, object]:
    """``hsp`` -> ("preset", "hsp"); ``key=value`` -> (key, value as bool (true or
    false), int, float or str)."""
    if "=" not in part:
        return "preset", part
    key, value = part.split("=", 1)
    if value.lower() in ("true", "false"):
        return key, value.lower() == "true"
    for kind in (int, float):
        try:
            return key, kind(value)
        except ValueError:
            pass
    return key, value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", type=int, default=12)
    parser.add_argument("--steps", type=int, default=200_000)
    parser.add_argument("--train-steps", type=int, default=131_072)
    parser.add_argument("--methods", default="reinforce,gail,bc-gail,bc-gail/hsp",
                        help="comma-separated algos, each optionally followed by "
                        "/PRESET and /KEY=VALUE config settings (bc-gail/hsp/disc_epochs=5)")
    parser.add_argument("--training-only", action="store_true",
                        help="skip the env-only table and the expert")
    args = parser.parse_args()
    torch.set_num_threads(1)
    import bcgail.envs  # noqa: F401 - registers the ids

    if not args.training_only:
        print(f"Key-Door {args.size}x{args.size}, env only, random actions")
        print(f"  gym.make, 1 env : {single_env_rate(args.size, args.steps // 10):>10,.0f} "
              "steps/s")
        for n in (1, 64, 256, 1024):
            print(f"  batched {n:>4} envs: {batched_rate(args.size, n, args.steps):>10,.0f} "
                  "steps/s")
        eps, sps = expert_rate(args.size, 200)
        print(f"A* expert: {eps:,.0f} episodes/s ({sps:,.0f} steps/s, planning included)")
    print(f"Training, {args.train_steps:,} steps each (env only: the same number of batched "
          "envs, random actions; seconds per iteration: collect / reward / update)")
    print(f"  {'method':<14}{'envs':>5}{'env only':>11}{'training':>10}{'steady':>9}"
          f"{'ratio':>7}   per iteration")
    for name in args.methods.split(","):
        algo, *parts = name.split("/")
        extra = dict(_setting(p) for p in parts)
        from bcgail.config import TrainConfig

        n_envs = TrainConfig.for_env(f"KeyDoor-{args.size}x{args.size}-v0", algo=algo,
                                     **extra).n_envs
        env_only = batched_rate(args.size, n_envs, args.steps)
        r = training_rate(algo, args.size, args.train_steps, **extra)
        print(f"  {name:<14}{n_envs:>5}{env_only:>11,.0f}{r['steps_per_s']:>10,.0f}"
              f"{r['steady_steps_per_s']:>9,.0f}"
              f"{r['steps_per_s'] / env_only:>7.3f}   {r['time_collect']:.3f} / "
              f"{r['time_reward']:.3f} / {r['time_update']:.3f} s per {r['batch']:,} steps",
              flush=True)


if __name__ == "__main__":
    main()
