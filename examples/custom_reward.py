"""A reward model of your own through the loop's seam, ``bcgail.RewardModel``: here a
fixed reward for being near the expert's states (a radial-basis "state density" reward),
in place of GAIL's discriminator.
"""

import numpy as np

import bcgail


class NearExpertReward:
    """r(s, a) = exp(-min_i ||s - s_i||^2 / bandwidth) over a sample of expert states
    (normalised by the agent's filter, as the loop hands them over)."""

    def __init__(self, bandwidth: float = 1.0, sample: int = 512) -> None:
        self.bandwidth, self.sample = bandwidth, sample
        self.expert: np.ndarray | None = None

    def update(self, policy: bcgail.Pairs, expert: bcgail.Pairs | None,
               iteration: int) -> dict[str, float]:
        assert expert is not None
        rows = np.random.default_rng(iteration).choice(len(expert), self.sample)
        self.expert = expert.obs[rows]
        return {}

    def reward(self, policy: bcgail.Pairs, env_rewards: np.ndarray) -> np.ndarray:
        assert self.expert is not None
        d2 = ((policy.obs[:, None, :] - self.expert[None]) ** 2).sum(-1).min(1)
        return np.exp(-d2 / self.bandwidth).astype(np.float32)

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        pass


run = bcgail.train(env="Hopper-v5", algo="gail", steps=32_768, eval_episodes=5,
                   reward_model=NearExpertReward(), out="runs/near-expert")
print(f"gail with NearExpertReward: return {run.final['return_mean']:.1f}, "
      f"normalised {run.final['normalized_score']:.2f}, "
      f"mean reward {run.metrics[-1]['reward_mean']:.3f}")
