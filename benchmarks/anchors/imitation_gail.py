"""The imitation library's GAIL on Hopper, timed: the anchor of benchmarks/throughput.py.

Runs in its own virtual environment (imitation pins gymnasium 0.29, which has Hopper-v4,
the same model as v5 for this purpose); see README.md here. PPO learner with the paper's
rollout size (8 envs x 2048 steps, 10 epochs, minibatches of 512), discriminator batches
of 128 and 5 discriminator updates per round. Demonstrations come from our shipped
Hopper-v5 file, read with NumPy only. Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import resource
import time
from pathlib import Path

import numpy as np
import torch
from imitation.algorithms.adversarial.gail import GAIL
from imitation.data.types import Trajectory
from imitation.rewards.reward_nets import BasicRewardNet
from imitation.util.networks import RunningNorm
from imitation.util.util import make_vec_env
from stable_baselines3 import PPO

# Read by path: this script runs in a virtual environment of its own, without bcgail.
DEMOS = (Path(__file__).resolve().parents[2] / "src" / "bcgail" / "assets" / "Hopper-v5"
         / "demos.npz")


def trajectories(n: int) -> list[Trajectory]:
    """Our demos as imitation trajectories (the final state repeated: only the pairs matter)."""
    with np.load(DEMOS, allow_pickle=False) as f:
        obs, acts, lengths = f["observations"], f["actions"], f["episode_lengths"]
    out, start = [], 0
    for length in lengths[:n]:
        o = obs[start:start + length]
        out.append(Trajectory(obs=np.concatenate([o, o[-1:]]), acts=acts[start:start + length],
                              infos=None, terminal=True))
        start += length
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--iterations", type=int, default=12)
    args = parser.parse_args()
    torch.set_num_threads(1)
    venv = make_vec_env("Hopper-v4", n_envs=8, rng=np.random.default_rng(0))
    learner = PPO("MlpPolicy", venv, n_steps=2048, batch_size=512, n_epochs=10,
                  learning_rate=3e-4, gamma=0.99, gae_lambda=0.95, ent_coef=0.0, seed=0,
                  device="cpu", policy_kwargs={"net_arch": [64, 64]})
    reward_net = BasicRewardNet(venv.observation_space, venv.action_space,
                                normalize_input_layer=RunningNorm)
    gail = GAIL(demonstrations=trajectories(4), demo_batch_size=128,
                gen_replay_buffer_capacity=16384, n_disc_updates_per_round=5, venv=venv,
                gen_algo=learner, reward_net=reward_net, allow_variable_horizon=True)
    steps = args.iterations * 8 * 2048
    start = time.perf_counter()
    gail.train(steps)
    elapsed = time.perf_counter() - start
    print(json.dumps({"steps_per_s": steps / elapsed,
                      "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))


if __name__ == "__main__":
    main()
