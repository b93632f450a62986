"""CarRacing env-only throughput: CarRacingFast-v0 beside gymnasium's CarRacing-v3, and how
their frames differ.

    python benchmarks/carracing.py [--envs 8] [--rounds 10] [--seeds 0 1 2]

Both run 8 envs in this one process on one thread: the fast env as
:class:`~bcgail.envs.carracing.env.CarRacingVectorEnv` (Box2D stepped per env, all frames
drawn in one NumPy pass), gymnasium's as ``SyncVectorEnv`` of ``CarRacing-v3`` with
same-step auto-reset, both with the same random actions (steer uniform in [-1, 1], gas
in [0, 1], brake in [0, 0.1]). They are timed in alternating blocks (``--rounds``
blocks each) so that a shared, loaded machine slows both alike: compare the ratio, not
the absolute rates, across machines. Beside wall-clock rates it prints rates per second
of this process's CPU time, which leave out the time a loaded machine gives to other
processes. The first 60 steps (the camera's zoom-in) are excluded as warm-up; the fast
env's 10 x 100 timed steps then run past the 1,000-step time limit, so its auto-reset
(a new track, its Box2D tiles and its edges) is in the rate.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core: before NumPy loads

import time  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
from gymnasium.vector import AutoresetMode, SyncVectorEnv  # noqa: E402

import bcgail.envs  # noqa: E402,F401 - registers the ids
from bcgail.envs.carracing.env import CarRacingVectorEnv  # noqa: E402
from bcgail.envs.carracing.compare import compare_frames  # noqa: E402


def random_actions(rng: np.random.Generator, steps: int, n: int) -> np.ndarray:
    """``(steps, n, 3)`` random actions that keep the car moving."""
    return np.stack([rng.uniform(-1, 1, (steps, n)), rng.uniform(0, 1, (steps, n)),
                     rng.uniform(0, 0.1, (steps, n))], axis=-1).astype(np.float32)


def timed_block(env: gym.vector.VectorEnv, actions: np.ndarray) -> np.ndarray:
    """Wall-clock and CPU seconds to step ``env`` through ``actions``."""
    wall, cpu = time.perf_counter(), time.process_time()
    for a in actions:
        env.step(a)
    return np.array([time.perf_counter() - wall, time.process_time() - cpu])


def main() -> None:
    """Print both envs' steps/s, their ratio and the frame differences."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--envs", type=int, default=8)
    p.add_argument("--rounds", type=int, default=10)
    p.add_argument("--fast-steps", type=int, default=100, help="batch steps per block")
    p.add_argument("--gym-steps", type=int, default=8, help="batch steps per block")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    args = p.parse_args()
    n = args.envs
    rng = np.random.default_rng(0)
    fast = CarRacingVectorEnv(n)
    ref = SyncVectorEnv([lambda: gym.make("CarRacing-v3") for _ in range(n)],
                        autoreset_mode=AutoresetMode.SAME_STEP)
    fast.reset(seed=0)
    ref.reset(seed=0)
    warm = random_actions(rng, 60, n)
    timed_block(fast, warm)
    timed_block(ref, warm)
    t_fast, t_ref = np.zeros(2), np.zeros(2)
    s_fast = s_ref = 0
    for _ in range(args.rounds):
        a = random_actions(rng, args.fast_steps, n)
        t_fast += timed_block(fast, a)
        s_fast += a.shape[0] * n
        a = random_actions(rng, args.gym_steps, n)
        t_ref += timed_block(ref, a)
        s_ref += a.shape[0] * n
    ref.close()
    r_fast, r_ref = s_fast / t_fast, s_ref / t_ref
    print(f"env steps/s, {n} envs, one thread ({os.cpu_count()} cores visible, "
          f"alternating blocks; per wall-clock second | per CPU second):")
    print(f"  CarRacingFast-v0 : {r_fast[0]:7,.0f} | {r_fast[1]:7,.0f}  ({s_fast:,} steps)")
    print(f"  CarRacing-v3     : {r_ref[0]:7,.0f} | {r_ref[1]:7,.0f}  ({s_ref:,} steps)")
    print(f"  ratio            : {r_fast[0] / r_ref[0]:6.1f}x | {r_fast[1] / r_ref[1]:6.1f}x")
    print("frames vs CarRacing-v3 (gray levels 0-255, same seed and actions, 200 steps):")
    for seed in args.seeds:
        d = compare_frames(seed)
        print(f"  seed {seed}: mean |diff| {d.mean:.2f} (max {d.max:.0f}); above the bottom "
              f"bar mean {d.mean_scene:.2f}, 99th pct {d.p99_scene:.0f}, max "
              f"{d.max_scene:.0f}; {d.steps} frames; same car path: {d.same_path}")


if __name__ == "__main__":
    main()
