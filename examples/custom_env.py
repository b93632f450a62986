"""Your own env and your own demonstrations: PointReach-v0 (examples/point_reach.py),
demos recorded from a scripted expert as plain arrays, and bc-gail trained on them
through an env factory.
"""

import gymnasium as gym
import numpy as np

import bcgail
from point_reach import PointReach, expert_action

# 10 expert episodes of 50 steps, recorded by hand.
env = PointReach()
observations, actions, returns = [], [], []
for episode in range(10):
    obs, _ = env.reset(seed=episode)
    total = 0.0
    for _ in range(50):
        act = expert_action(obs)
        observations.append(obs)
        actions.append(act)
        obs, reward, *_ = env.step(act)
        total += reward
    returns.append(total)
# The lower anchor of the normalised score: uniformly random actions from the same starts.
random_returns = []
for episode in range(10):
    env.reset(seed=episode)
    random_returns.append(sum(env.step(env.action_space.sample())[1] for _ in range(50)))
demos = bcgail.Demonstrations.from_arrays(
    np.array(observations), np.array(actions), episode_lengths=[50] * 10,
    episode_returns=returns, expert_return=float(np.mean(returns)),
    random_return=float(np.mean(random_returns)))

# A factory, so that bcgail can make as many envs as it needs (n_envs, evaluation); the
# time limit ends its episodes, as gym.make("PointReach-v0") would.
run = bcgail.train(env=lambda: gym.wrappers.TimeLimit(PointReach(), 50), demos=demos,
                   out="runs/point-reach", algo="bc-gail", steps=8_192, n_envs=4,
                   n_steps=256, n_demos=10, half_life=2.0, eval_episodes=10)
print(f"expert {np.mean(returns):.1f}, random {np.mean(random_returns):.1f}; "
      f"bc-gail {run.final['return_mean']:.1f} (normalised {run.final['normalized_score']:.2f})")
