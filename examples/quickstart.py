"""The Python quickstart: bc-gail on Hopper-v5 from the shipped expert demos, then the
trained policy acting as a Stable-Baselines3 policy would.

A short budget (2 iterations of 16,384 steps) so that it runs in about a minute; the
paper's budget is ``steps=1_000_000``.
"""

import gymnasium as gym

import bcgail

config = bcgail.TrainConfig.for_env("Hopper-v5", algo="bc-gail", steps=32_768,
                                    eval_episodes=5)
run = bcgail.train(config, out="runs/quickstart")
print(f"trained {run.final['env_steps']} steps: return {run.final['return_mean']:.1f}, "
      f"normalised {run.final['normalized_score']:.2f}")

policy = bcgail.load_policy(run.directory)
env = gym.make("Hopper-v5")
obs, _ = env.reset(seed=0)
action, _ = policy.predict(obs, deterministic=True)
print("action at the first state:", action.round(3))

result = bcgail.evaluate(policy, "Hopper-v5", episodes=3, deterministic=True)
print(f"mean-action return over 3 episodes: {result.mean:.1f}")
