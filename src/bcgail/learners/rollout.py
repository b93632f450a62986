"""Collecting a fixed-length rollout from a vectorised environment."""

from __future__ import annotations

from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

from bcgail.nets.normalizer import ObservationNormalizer
from bcgail.nets.policy import NumpyPolicy


@dataclass
class Rollout:
    """``(T, N, ...)`` arrays of one rollout; observations are already normalised.

    ``actions`` are what the policy sampled (for the policy gradient); ``env_actions``
    are what the environment executed after clipping to its bounds (for reward models,
    which compare them with the expert's executed actions).
    """

    obs: np.ndarray
    raw_obs: np.ndarray
    actions: np.ndarray
    env_actions: np.ndarray
    logp: np.ndarray
    values: np.ndarray
    next_values: np.ndarray
    env_rewards: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    # the raw observation each step led to (an ended episode's last one, not the reset
    # one), kept only when the collector is asked to (``keep_next_obs``)
    next_raw_obs: np.ndarray | None = None
    episode_returns: list[float] = field(default_factory=list)
    episode_lengths: list[int] = field(default_factory=list)

    @property
    def size(self) -> int:
        """Number of transitions."""
        return int(self.values.size)


class RolloutCollector:
    """Steps ``envs`` with a policy snapshot, keeping the current observation between calls.

    Args:
        envs: a gymnasium vector env with same-step auto-reset.
        normalizer: observation normalisation, read but not updated here.
        n_steps: steps per env per rollout.
        rng: the generator for action noise.
        seed: seed of the first reset (env ``i`` gets ``seed + i``).
        keep_next_obs: also record the raw observation each step led to
            (``Rollout.next_raw_obs``), for reward models of transitions.
    """

    def __init__(self, envs: gym.vector.VectorEnv, normalizer: ObservationNormalizer,
                 n_steps: int, rng: np.random.Generator, seed: int | None = None,
                 keep_next_obs: bool = False) -> None:
        self.envs, self.normalizer, self.n_steps, self.rng = envs, normalizer, n_steps, rng
        self.keep_next_obs = keep_next_obs
        self.n_envs = envs.num_envs
        self.discrete = isinstance(envs.single_action_space, gym.spaces.Discrete)
        space = envs.single_action_space
        self.low = None if self.discrete else space.low.astype(np.float32)
        self.high = None if self.discrete else space.high.astype(np.float32)
        self.restart(seed)

    def restart(self, seed: int | None) -> None:
        """Reset every env (env ``i`` with ``seed + i``) and forget partial episodes."""
        self.obs, _ = self.envs.reset(seed=seed)
        self.ep_return = np.zeros(self.n_envs)
        self.ep_length = np.zeros(self.n_envs, dtype=np.int64)

    def collect(self, policy: NumpyPolicy) -> Rollout:
        """Run ``n_steps`` vector steps and return them."""
        T, N = self.n_steps, self.n_envs
        obs_shape = self.envs.single_observation_space.shape
        act_shape = () if self.discrete else self.envs.single_action_space.shape
        act_dtype = np.int64 if self.discrete else np.float32
        # uint8 images bypass the filter: kept as uint8, and one array serves as both
        # (16,384 float32 frame stacks twice over would be 19 GB; 1,024 uint8 ones 38 MB).
        pixels = (self.envs.single_observation_space.dtype == np.uint8
                  and not self.normalizer.enabled)
        obs_buf = np.zeros((T, N, *obs_shape), np.uint8 if pixels else np.float32)
        r = Rollout(
            obs=obs_buf,
            raw_obs=obs_buf if pixels else np.zeros((T, N, *obs_shape), np.float32),
            actions=np.zeros((T, N, *act_shape), act_dtype),
            env_actions=np.zeros((T, N, *act_shape), act_dtype),
            logp=np.zeros((T, N), np.float32), values=np.zeros((T, N), np.float32),
            next_values=np.zeros((T, N), np.float32), env_rewards=np.zeros((T, N), np.float32),
            terminated=np.zeros((T, N), bool), truncated=np.zeros((T, N), bool))
        if self.keep_next_obs:
            r.next_raw_obs = np.zeros((T, N, *obs_shape), obs_buf.dtype)
        norm = self.normalizer
        obs_n = norm(self.obs).reshape(N, -1)
        for t in range(T):
            r.raw_obs[t] = self.obs
            if not pixels:  # (for pixels obs and raw_obs are one array, written above)
                r.obs[t] = obs_n.reshape(N, *obs_shape)
            action, logp, r.values[t] = policy.act_value(obs_n, self.rng)
            env_action = action if self.discrete else np.clip(action, self.low, self.high)
            self.obs, reward, term, trunc, info = self.envs.step(env_action)
            if r.next_raw_obs is not None:
                r.next_raw_obs[t] = self.obs
                for i in np.flatnonzero(term | trunc):  # not the reset observation
                    r.next_raw_obs[t, i] = info["final_obs"][i]
            r.actions[t], r.env_actions[t], r.logp[t] = action, env_action, logp
            r.env_rewards[t], r.terminated[t], r.truncated[t] = reward, term, trunc
            obs_n = norm(self.obs).reshape(N, -1)
            self.ep_return += reward
            self.ep_length += 1
            done = term | trunc
            if done.any():
                self._finish_episodes(r, t, done, trunc, info, policy)
        # Within an episode the next state's value is the next row's; at an episode end
        # next_values already holds V(final obs) (truncation) or is masked (termination).
        following = np.concatenate([r.values[1:], policy.value(obs_n)[None]])
        ended = r.truncated | r.terminated
        r.next_values = np.where(ended, r.next_values, following).astype(np.float32)
        return r

    def _finish_episodes(self, r: Rollout, t: int, done: np.ndarray, trunc: np.ndarray,
                         info: dict, policy: NumpyPolicy) -> None:
        for i in np.flatnonzero(done):
            r.episode_returns.append(float(self.ep_return[i]))
            r.episode_lengths.append(int(self.ep_length[i]))
            self.ep_return[i], self.ep_length[i] = 0.0, 0
        truncated_only = np.flatnonzero(trunc & ~r.terminated[t])
        if len(truncated_only):
            # Bootstrap a time limit from V(last observation), not from the reset one.
            final = np.stack([info["final_obs"][i] for i in truncated_only])
            final_n = self.normalizer(final).reshape(len(truncated_only), -1)
            r.next_values[t, truncated_only] = policy.value(final_n)
