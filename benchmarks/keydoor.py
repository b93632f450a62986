"""Key-Door throughput: env-only steps/s for one env and for batches of envs, the A*
expert's speed, and end-to-end training steps/s of the grid's methods.

    python benchmarks/keydoor.py [--size 12] [--steps 200000] [--train-steps 131072]

Env-only rates use random actions; "gym.make" is the registered single env through
gymnasium's wrappers, "batched N" is :class:`KeyDoorVectorEnv` with N envs in one NumPy
step (auto-reset included). Training runs use the grid's defaults.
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
    from bcgail.envs.keydoor import KeyDoorVectorEnv

    env = KeyDoorVectorEnv(n, size)
    env.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, 6, (max(1, steps // n), n))
    start = time.perf_counter()
    for a in actions:
        env.step(a)
    return actions.size / (time.perf_counter() - start)


def expert_rate(size: int, episodes: int) -> tuple[float, float]:
    """Episodes/s and steps/s of the A* expert playing in one env."""
    from bcgail.experts.astar import AStarExpert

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
    from bcgail import training
    from bcgail.config import TrainConfig

    env = f"KeyDoor-{size}x{size}-v0"
    config = TrainConfig.for_env(env, algo=algo, steps=steps, eval_episodes=1, **overrides)
    rows: list[dict] = []
    with tempfile.TemporaryDirectory() as d:
        training.run(training.prepare(config, Path(d) / "run"), rows.append, tensorboard=False)
    steady = rows[len(rows) // 2:]
    per_iter = {k: float(np.median([r[k] for r in steady]))
                for k in ("time_collect", "time_reward", "time_update")}
    return {"steps_per_s": rows[-1]["env_steps"] / rows[-1]["wall_time"], **per_iter}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", type=int, default=12)
    parser.add_argument("--steps", type=int, default=200_000)
    parser.add_argument("--train-steps", type=int, default=131_072)
    args = parser.parse_args()
    torch.set_num_threads(1)
    import bcgail.envs  # noqa: F401 - registers the ids

    print(f"Key-Door {args.size}x{args.size}, env only, random actions")
    print(f"  gym.make, 1 env : {single_env_rate(args.size, args.steps // 10):>10,.0f} steps/s")
    for n in (1, 64, 256, 1024):
        print(f"  batched {n:>4} envs: {batched_rate(args.size, n, args.steps):>10,.0f} steps/s")
    eps, sps = expert_rate(args.size, 200)
    print(f"A* expert: {eps:,.0f} episodes/s ({sps:,.0f} steps/s, planning included)")
    print(f"Training, {args.train_steps:,} steps each, the grid's defaults "
          "(seconds per 2,048-step iteration: collect / reward / update)")
    for name, algo, extra in (("reinforce", "reinforce", {}), ("gail", "gail", {}),
                              ("bc-gail", "bc-gail", {})):
        r = training_rate(algo, args.size, args.train_steps, **extra)
        print(f"  {name:<10}{r['steps_per_s']:>8,.0f} steps/s   {r['time_collect']:.3f} / "
              f"{r['time_reward']:.3f} / {r['time_update']:.3f}")


if __name__ == "__main__":
    main()
