"""The one on-policy loop every method shares.

One iteration: rollout -> reward model update -> rewards (normalised) -> GAE ->
learner update with ``(1 - alpha) * L_PG + alpha * L_BC`` -> filter update -> log.
The reward model and the extra loss (with its weight alpha from a schedule) are the two
seams; nothing here knows which method it runs, nor what the extra loss is (the paper's
method hands in its BC term from ``bcgail.pipeline.training``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from bcgail.checkpoint import to_arrays
from bcgail.errors import NumericalError
from bcgail.learners.base import ExtraTerm, PolicyBatch
from bcgail.learners.gae import gae
from bcgail.learners.rollout import Rollout, RolloutCollector
from bcgail.nets.agent import Agent
from bcgail.nets.mlp import flat_params
from bcgail.rewards.background import BackgroundRewardModel
from bcgail.rewards.base import Pairs, RewardModel
from bcgail.rewards.normalization import ReturnStdNormalizer
from bcgail.schedules import AlphaSchedule


def params_finite(module: torch.nn.Module) -> bool:
    """Whether every parameter of ``module`` is finite."""
    with torch.no_grad():
        # A NaN or an infinity anywhere makes the sum of sums non-finite, so a finite sum
        # settles it in one cheap pass (0.15 against 2.1 ms for checking every element of
        # the 12x12 policy); a sum that is not finite may be an overflow alone, so then
        # every element is checked.
        if math.isfinite(float(torch.stack([p.sum() for p in module.parameters()]).sum())):
            return True
        return bool(torch.isfinite(flat_params(module)).all())


def check_finite(row: dict[str, Any], rewards: np.ndarray, agent: Agent, iteration: int) -> None:
    """Raise :class:`NumericalError` if a loss, a reward or a parameter is not finite."""
    bad = [k for k, v in row.items() if isinstance(v, float) and not math.isfinite(v)]
    if not np.isfinite(rewards).all():
        bad.append("rewards")
    if not params_finite(agent.policy):
        bad.append("policy parameters")
    if bad:
        raise NumericalError(
            f"non-finite {', '.join(bad)} at iteration {iteration}; the last checkpoint is "
            "kept; lower --lr or check the demonstrations for extreme values")


def flat_actions(actions: np.ndarray) -> np.ndarray:
    """``(T, N, act_dim)`` Box actions to ``(T*N, act_dim)``, ``(T, N)`` discrete to ``(T*N,)``."""
    t, n = actions.shape[:2]
    return actions.reshape(t * n, -1) if actions.ndim > 2 else actions.reshape(t * n)


# Builds the extra loss of one policy update from alpha and the expert pairs (through the
# agent's current filter): the seam through which the paper's BC term reaches the loop.
ExtraLossFactory = Callable[[float, Pairs], ExtraTerm]


@dataclass
class LoopSettings:
    """What the loop itself needs besides its components.

    ``lr_iterations`` is the learning-rate horizon: the rate decays linearly to 0 over that
    many iterations, so a run of ``iterations < lr_iterations`` is the exact prefix of the
    longer run. ``reward_actions`` is what reward models see of the policy's actions:
    ``"executed"`` (clipped to the bounds) or ``"sampled"`` (the raw sample).
    """

    iterations: int
    n_steps: int
    gamma: float
    gae_lambda: float
    normalize_reward: bool
    freeze_obs_norm_at: int | None
    lr_iterations: int | None = None
    reward_actions: str = "executed"
    # True: the rollout's rewards come from the reward model as it was before this
    # iteration's update on that same rollout (False: after it, as in the authors' code)
    reward_before_update: bool = False
    # a time-limit step's advantage: "bootstrap" from V(final obs), or "zero" (the
    # authors' code; bcgail.learners.gae)
    truncation: str = "bootstrap"


class OnPolicyLoop:
    """Runs ``settings.iterations`` iterations of collect-and-learn.

    Args:
        envs: vectorised env with same-step auto-reset.
        agent: policy and observation filter (trained in place).
        learner: an object with ``update(batch, fraction_done, pg_weight, extra)``.
        reward_model: where rewards come from (see :class:`RewardModel`).
        schedule: alpha per iteration, or None for no extra loss.
        expert: expert (raw obs, actions) for the reward model and the extra loss.
        settings: loop settings.
        rng, generator: NumPy and torch random sources.
        seed: seed of the environments' first reset.
        extra_loss: builds the extra policy loss of an update from alpha and the expert
            pairs (the BC term), used while alpha > 0; None for no extra loss.
    """

    def __init__(self, envs: gym.vector.VectorEnv, agent: Agent, learner: Any,
                 reward_model: RewardModel, schedule: AlphaSchedule | None,
                 expert: tuple[np.ndarray, np.ndarray] | None, settings: LoopSettings,
                 rng: np.random.Generator, generator: torch.Generator, seed: int = 0,
                 extra_loss: ExtraLossFactory | None = None) -> None:
        self.envs, self.agent, self.learner = envs, agent, learner
        self.extra_loss = extra_loss
        self.reward_model, self.schedule, self.expert = reward_model, schedule, expert
        self._static_expert: Pairs | None = None
        self._snapshot: Any = None
        self.settings, self.generator = settings, generator
        # Reward models of transitions (potential-based shaping) also need s'.
        self.collector = RolloutCollector(
            envs, agent.normalizer, settings.n_steps, rng, seed,
            keep_next_obs=bool(getattr(reward_model, "needs_next_obs", False)))
        self.return_norm = ReturnStdNormalizer(envs.num_envs, settings.gamma)
        self.seed = seed
        self.iteration = 0
        self.env_steps = 0
        self.wall_time = 0.0  # seconds spent in run(), across resumes

    def run(self, on_iteration: Callable[[dict[str, Any]], None] | None = None) -> None:
        """Run the remaining iterations, calling ``on_iteration(row)`` after each."""
        start, before = time.perf_counter(), self.wall_time
        while self.iteration < self.settings.iterations:
            row = self.step()
            self.wall_time = row["wall_time"] = before + time.perf_counter() - start
            if on_iteration is not None:
                on_iteration(row)

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue from this iteration boundary."""
        return {"iteration": self.iteration, "env_steps": self.env_steps,
                "wall_time": self.wall_time,
                "agent": self.agent.state_dict(),
                "optimizer": self.learner.optimizer.state_dict(),
                "reward_model": self.reward_model.state_dict(),
                "return_norm": self.return_norm.state_dict(),
                "numpy_rng": self.collector.rng.bit_generator.state,
                "torch_rng": self.generator.get_state()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Continue from a :meth:`state_dict`.

        The environments cannot be saved in general, so they restart from fresh episodes
        (seeded from the run's seed and the iteration); the learning state is exact.
        """
        self.iteration, self.env_steps = int(state["iteration"]), int(state["env_steps"])
        self.wall_time = float(state["wall_time"])
        self.agent.load_state_dict(state["agent"])
        self.learner.optimizer.load_state_dict(state["optimizer"])
        self.reward_model.load_state_dict(state["reward_model"])
        self.return_norm.load_state_dict(to_arrays(state["return_norm"]))
        self.collector.rng.bit_generator.state = state["numpy_rng"]
        self.generator.set_state(state["torch_rng"])
        self.collector.restart(self.seed + 7919 * self.iteration)

    def _expert_pairs(self) -> Pairs:
        """The expert's pairs through the agent's current filter (which their states never
        update). Once the filter is static the same object is returned, so that reward
        models can keep what they derive from it."""
        assert self.expert is not None
        norm = self.agent.normalizer
        static = not norm.enabled or norm.frozen
        if static and self._static_expert is not None:
            return self._static_expert
        obs, actions = self.expert
        pairs = Pairs(self.agent.normalize_flat(obs), actions, obs.reshape(len(obs), -1))
        self._static_expert = pairs if static else None
        return pairs

    def step(self) -> dict[str, Any]:
        """One iteration; returns its metrics row."""
        s, j, agent = self.settings, self.iteration, self.agent
        t0 = time.perf_counter()
        # The last rollout's snapshot, given the current weights (nothing else holds it).
        self._snapshot = agent.policy.snapshot(reuse=self._snapshot)
        rollout = self.collector.collect(self._snapshot)
        t1 = time.perf_counter()

        n = rollout.size
        seen = rollout.actions if s.reward_actions == "sampled" else rollout.env_actions
        policy_pairs = Pairs(rollout.obs.reshape(n, -1), flat_actions(seen),
                             rollout.raw_obs.reshape(n, -1))
        if rollout.next_raw_obs is not None:
            policy_pairs.next_obs = agent.normalize_flat(rollout.next_raw_obs.reshape(n, -1))
            policy_pairs.terminated = rollout.terminated.reshape(n)
        expert_pairs = None
        if self.expert is not None:
            expert_pairs = self._expert_pairs()
        row: dict[str, Any]
        background = isinstance(self.reward_model, BackgroundRewardModel)
        if background:
            # Scored before the update, which runs in its worker during the policy update.
            rewards = self.reward_model.reward_then_update(  # type: ignore[union-attr]
                policy_pairs, rollout.env_rewards.reshape(n), expert_pairs, j)
            row = {}
        elif s.reward_before_update:
            rewards = self.reward_model.reward(policy_pairs, rollout.env_rewards.reshape(n))
            row = dict(self.reward_model.update(policy_pairs, expert_pairs, j))
        else:
            row = dict(self.reward_model.update(policy_pairs, expert_pairs, j))
            rewards = self.reward_model.reward(policy_pairs, rollout.env_rewards.reshape(n))
        rewards = rewards.reshape(rollout.env_rewards.shape)
        row["reward_mean"] = float(rewards.mean())
        if s.normalize_reward:
            rewards = self.return_norm(rewards, rollout.terminated | rollout.truncated)
        t2 = time.perf_counter()

        adv, returns = gae(rewards, rollout.values, rollout.next_values, rollout.terminated,
                           rollout.truncated, s.gamma, s.gae_lambda, s.truncation)
        alpha = self.schedule(j, self.env_steps) if self.schedule is not None else 0.0
        extra = None
        if alpha > 0 and expert_pairs is not None and self.extra_loss is not None:
            extra = self.extra_loss(alpha, expert_pairs)
        horizon = s.lr_iterations or s.iterations
        metrics = self.learner.update(self._batch(rollout, adv, returns),
                                      fraction_done=j / horizon, pg_weight=1.0 - alpha,
                                      extra=extra)
        row.update(metrics)
        if extra is not None:
            row.update(extra.metrics())
        if background:
            row.update(self.reward_model.finish_update())  # type: ignore[union-attr]
        t3 = time.perf_counter()

        check_finite(row, rewards, agent, j)
        if s.freeze_obs_norm_at is None or j < s.freeze_obs_norm_at:
            agent.normalizer.update(rollout.raw_obs)
        if s.freeze_obs_norm_at is not None and j + 1 >= s.freeze_obs_norm_at:
            # Its last update is done: say so, so that the expert pairs through it (and
            # what reward models derive from them) are built once, not every iteration.
            agent.normalizer.frozen = True
        self.iteration += 1
        self.env_steps += n
        row.update(iteration=j, env_steps=self.env_steps, alpha=alpha,
                   episode_return=float(np.mean(rollout.episode_returns))
                   if rollout.episode_returns else None,
                   episodes=len(rollout.episode_returns),
                   steps_per_s=n / (t3 - t0), time_collect=t1 - t0, time_reward=t2 - t1,
                   time_update=t3 - t2)
        return row

    def _batch(self, r: Rollout, adv: np.ndarray, returns: np.ndarray) -> PolicyBatch:
        n = r.size
        # To the nets' device (a no-op on the CPU): the rollout buffers are NumPy, filled
        # by the envs, which step on the CPU.
        device = next(self.agent.policy.parameters()).device

        def put(array: np.ndarray) -> torch.Tensor:
            return torch.from_numpy(array).to(device)

        return PolicyBatch(
            obs=put(r.obs.reshape(n, -1)), actions=put(flat_actions(r.actions)),
            logp=put(r.logp.reshape(n)), values=put(r.values.reshape(n)),
            advantages=put(adv.reshape(n)), returns=put(returns.reshape(n)))
