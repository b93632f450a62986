"""Does a cloned Key-Door policy generalise to new layouts? BC with each encoder.

    python benchmarks/keydoor_encoders.py [--size 8] [--train 180] [--epochs 60]
                                          [--encoders mlp,conv,ego,ego-mlp]

Supervised BC of the library's actor (``ActorCritic`` with ``encoder="mlp"``,
``"conv"``, ``"ego"`` or ``"ego-mlp"``; ``--encoders`` picks) on the first ``--train``
shipped A* trajectories, Adam at a constant 1e-3, minibatches of 128; then the validation
accuracy on the last 20 trajectories (layouts it never saw) and the success rate of 200
fresh episodes, with sampled and greedy actions.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from bcgail.data.demonstrations import load_demos
from bcgail.envs.keydoor.env import KeyDoorVectorEnv
from bcgail.nets.agent import Agent
from bcgail.shipped import shipped_demos


def success_rate(policy, env: KeyDoorVectorEnv, size: int, seed: int,  # type: ignore[no-untyped-def]
                 deterministic: bool) -> float:
    """Fraction of ``env.num_envs`` fresh episodes that reach the goal."""
    rng = np.random.default_rng(seed)
    o, _ = env.reset(seed=10_000 + seed)
    done = np.zeros(env.num_envs, dtype=bool)
    success = np.zeros(env.num_envs)
    for _ in range(8 * size):
        a, _ = policy.act(o.reshape(env.num_envs, -1).astype(np.float32), rng, deterministic)
        o, r, terminated, truncated, _ = env.step(a)
        success += r * ~done
        done |= terminated | truncated
    return float(success.mean())


def clone(size: int, encoder: str, n_train: int, epochs: int, seed: int
          ) -> tuple[float, float, float, float]:
    """Validation accuracy, success rates (sampled, greedy) and seconds for one encoder."""
    torch.manual_seed(seed)
    path = shipped_demos(f"KeyDoor-{size}x{size}-v0")
    if path is None:
        raise SystemExit(f"error: no shipped demos for size {size}; use 8, 10 or 12")
    demos = load_demos(path)
    if n_train > demos.n_episodes - 20:
        raise SystemExit(f"error: --train must leave 20 of {demos.n_episodes} trajectories")
    obs = torch.from_numpy(demos.observations.reshape(len(demos.observations), -1))
    actions = torch.from_numpy(demos.actions)
    ends = np.cumsum(demos.episode_lengths)
    train = np.arange(ends[n_train - 1])
    val = np.arange(ends[demos.n_episodes - 21], ends[-1])
    env = KeyDoorVectorEnv(200, size)
    agent = Agent.for_spaces(env.single_observation_space, env.single_action_space,
                             encoder=encoder)
    policy = agent.policy
    opt = torch.optim.Adam(policy.parameters(), lr=1e-3)
    rng = np.random.default_rng(seed)
    start = time.perf_counter()
    for _ in range(epochs):
        perm = rng.permutation(train)
        for i in range(0, len(perm), 128):
            rows = perm[i:i + 128]
            loss = -policy.distribution(obs[rows]).log_prob(actions[rows]).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    seconds = time.perf_counter() - start
    with torch.no_grad():
        accuracy = float((policy.distribution(obs[val]).logits.argmax(1) == actions[val])
                         .float().mean())
    snap = policy.snapshot()
    return (accuracy, success_rate(snap, env, size, seed, False),
            success_rate(snap, env, size, seed, True), seconds)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=8)
    parser.add_argument("--train", type=int, default=180, help="training trajectories")
    parser.add_argument("--epochs", type=int, default=60)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--encoders", default="mlp,conv,ego,ego-mlp",
                        help="comma-separated encoders to compare")
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"Key-Door {args.size}x{args.size}: BC from {args.train} A* trajectories, "
          f"{args.epochs} epochs; accuracy on 20 unseen trajectories, success over 200 "
          "new episodes")
    for encoder in args.encoders.split(","):
        acc, sampled, greedy, seconds = clone(args.size, encoder, args.train, args.epochs,
                                              args.seed)
        print(f"  {encoder:7s} val accuracy {acc:.3f}  success {sampled:.3f} sampled, "
              f"{greedy:.3f} greedy  ({seconds:.0f} s of training)", flush=True)


if __name__ == "__main__":
    main()
