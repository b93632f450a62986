"""A training run from a :class:`TrainConfig`: validate everything, then build the method's
composition, run it, save the policy and evaluate it."""

from __future__ import annotations

import csv
import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from bcgail.algos.bc import BCConfig, split_train_val, train_bc
from bcgail.algos.registry import METHODS, Method
from bcgail.atomic import can_create, write_atomic, write_json_atomic
from bcgail.checkpoint import CHECKPOINT, load_checkpoint, save_checkpoint
from bcgail.config import TrainConfig
from bcgail.data.demonstrations import Demonstrations, check_fits_env, load_demos
from bcgail.envs import make_env, make_vec_env
from bcgail.errors import UserError
from bcgail.evaluation import EvalResult, evaluate, normalized_score
from bcgail.learners.loop import LoopSettings, OnPolicyLoop
from bcgail.learners.base import LearnerConfig
from bcgail.learners.policy_gradient import make_policy_gradient
from bcgail.learners.ppo import make_ppo
from bcgail.metrics import MetricsLogger, truncate_metrics
from bcgail.nets.agent import Agent
from bcgail.nets.policy import grid_shape, obs_categories, space_dims
from bcgail.rewards.base import EnvReward
from bcgail.rewards.gail import DiscriminatorConfig, GAILDiscriminator
from bcgail.rewards.red import RED, SAIL, REDConfig
from bcgail.rewards.wasserstein import WassersteinCritic
from bcgail.schedules import AlphaSchedule, Constant, HalfLife, HalfLifeSteps
from bcgail.shipped import shipped_demos


@dataclasses.dataclass
class Prepared:
    """A validated run, ready to start: nothing has been written yet."""

    config: TrainConfig
    method: Method
    out: Path
    demos: Demonstrations | None
    resume: bool = False


def method_for(algo: str) -> Method:
    """The method named ``algo``, or :class:`UserError` listing the known ones."""
    if algo not in METHODS:
        raise UserError(f"unknown algo {algo!r}; choose one of {', '.join(METHODS)}")
    return METHODS[algo]


def schedule_for(config: TrainConfig, method: Method) -> AlphaSchedule | None:
    """The alpha schedule of this run (None when the method has no BC term)."""
    if not method.bc_term:
        return None
    if config.alpha is not None:
        return Constant(config.alpha)
    if config.half_life_steps is not None:
        return HalfLifeSteps(config.half_life_steps)
    assert config.half_life is not None
    return HalfLife(config.half_life)


def check_out_dir(out: Path, config: TrainConfig) -> bool:
    """Whether ``out`` holds an unfinished run of this very config (to resume).

    Refuses a finished run, a run of another config, any other non-empty directory, and a
    path that cannot be created.
    """
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out} is a file; pass a directory path")
    if out.is_dir() and any(out.iterdir()):
        saved_path = out / "config.json"
        if not saved_path.is_file():
            raise UserError(f"--out {out} is not empty and holds no run; pass a new "
                            "directory or delete it")
        if (out / "final.json").exists():
            raise UserError(f"--out {out} already holds a finished run; pass a new directory "
                            "or delete it")
        try:
            saved = json.loads(saved_path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise UserError(f"cannot read {saved_path} ({exc}); pass a new --out") from None
        wanted = config.to_dict()
        differ = sorted(k for k in set(saved) | set(wanted) if saved.get(k) != wanted.get(k))
        if differ:
            raise UserError(f"--out {out} holds an unfinished run with a different config "
                            f"({', '.join(differ)}); repeat its flags to resume it, or pass a "
                            "new directory")
        return True
    if not can_create(out):
        raise UserError(f"cannot create {out} (no write permission or a file in the way); "
                        "pass an --out under a writable directory")
    return False


def prepare(config: TrainConfig, out: str | Path) -> Prepared:
    """Validate the config, the env, the demos and ``out``; resolve defaults.

    Raises :class:`UserError` for anything wrong; writes nothing.
    """
    config = dataclasses.replace(config)
    config.validate()
    method = method_for(config.algo)
    if config.alpha is not None and not method.bc_term:
        raise UserError(f"--alpha applies to bc-gail only, not {config.algo}; drop --alpha")
    if config.frozen_discriminator:
        if config.algo != "bc-gail":
            raise UserError(f"--frozen-discriminator applies to bc-gail only, not {config.algo}")
        # The ablation of method.md 3: random rewards and alpha held at 0.5 unless given.
        config.alpha = 0.5 if config.alpha is None else config.alpha
    if method.learner is not None:
        config.learner = method.learner
    if config.learner != "ppo":
        # A2C and REINFORCE are on-policy: one pass over each rollout.
        config.epochs = 1
    if config.learner == "reinforce":
        config.gae_lambda = 1.0  # Monte-Carlo returns minus the baseline, no GAE
    if method.reward == "env":
        # An RL expert keeps adapting its filter; only imitation freezes it (method.md 2).
        config.freeze_obs_norm_at = None
    if method.pretrain_bc:
        # The filter is fitted to the expert states for BC and kept for GAIL (see _run_loop).
        config.freeze_obs_norm_at = 0
    env = make_env(config.env)
    if config.encoder == "conv" and grid_shape(env.observation_space) is None:
        raise UserError(f"--encoder conv needs a 2-D grid of object ids, not observations "
                        f"{env.observation_space}; use --encoder mlp")
    demos = None
    if method.needs_demos:
        if config.demos is None:
            shipped = shipped_demos(config.env)
            if shipped is None:
                raise UserError(f"no demonstrations ship for {config.env}; pass --demos FILE "
                                "(make one with `bcgail demos collect`)")
            config.demos = str(shipped)
        demos = load_demos(config.demos)
        check_fits_env(demos, config.env, env.observation_space, env.action_space)
        demos = demos.first(config.n_demos)
    env.close()
    out = Path(out)
    resume = check_out_dir(out, config)
    return Prepared(config, method, out, demos, resume)


def run(prep: Prepared, on_iteration: Callable[[dict[str, Any]], None] | None = None,
        tensorboard: bool = True) -> dict[str, Any]:
    """Train, save ``policy.pt``, evaluate, write ``final.json``; return the final record."""
    cfg, method, out, demos = prep.config, prep.method, prep.out, prep.demos
    # The nets are tiny: one thread avoids the contention (and spin-waiting) that several
    # threads cause on a small, shared machine, and keeps runs reproducible.
    torch.set_num_threads(1)
    out.mkdir(parents=True, exist_ok=True)
    if not prep.resume:
        write_json_atomic(out / "config.json", cfg.to_dict())
    checkpoint = load_checkpoint(out / CHECKPOINT) if (out / CHECKPOINT).exists() else None
    # Rows logged after the last checkpoint are run again: drop them so none is doubled.
    truncate_metrics(out / "metrics.csv", int(checkpoint["iteration"]) if checkpoint else 0)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    generator = torch.Generator().manual_seed(cfg.seed)
    start = time.perf_counter()
    logger = MetricsLogger(out, tensorboard=tensorboard)
    try:
        if method.supervised:
            agent, env_steps = _run_bc(cfg, demos, generator, logger, on_iteration, out), 0
            # (pure BC takes no environment steps while it learns)
        else:
            agent, env_steps = _run_loop(cfg, method, demos, rng, generator, logger,
                                         on_iteration, out, checkpoint)
    finally:
        logger.close()
    agent.save(out / "policy.pt")
    train_time = time.perf_counter() - start
    result = evaluate(agent, cfg.env, cfg.eval_episodes, deterministic=cfg.eval_deterministic)
    final = final_record(result, demos, cfg.eval_deterministic)
    final.update(env_steps=env_steps, train_time_s=train_time,
                 steps_per_s=env_steps / train_time if env_steps else None)
    write_json_atomic(out / "final.json", final)
    return final


def final_record(result: EvalResult, demos: Demonstrations | None, deterministic: bool
                 ) -> dict[str, Any]:
    """The evaluation as JSON, with the expert-normalised score when demos carry anchors."""
    record: dict[str, Any] = {"return_mean": result.mean, "return_std": result.std,
                              "episodes": len(result.returns), "returns": result.returns,
                              "deterministic": deterministic}
    meta = demos.metadata if demos is not None else {}
    expert, random = meta.get("expert_return"), meta.get("random_return")
    if expert and random:
        record.update(expert_return=expert["mean"], random_return=random["mean"],
                      normalized_score=normalized_score(result.mean, expert["mean"],
                                                        random["mean"]))
    return record


def _spaces(env_id: str) -> tuple[Any, Any]:
    env = make_env(env_id)
    spaces = env.observation_space, env.action_space
    env.close()
    return spaces


def _run_loop(cfg: TrainConfig, method: Method, demos: Demonstrations | None,
              rng: np.random.Generator, generator: torch.Generator, logger: MetricsLogger,
              on_iteration: Callable[[dict[str, Any]], None] | None, out: Path,
              checkpoint: dict[str, Any] | None) -> tuple[Agent, int]:
    envs = make_vec_env(cfg.env, cfg.n_envs, cfg.seed, cfg.env_workers)
    agent = Agent.for_spaces(envs.single_observation_space, envs.single_action_space,
                             shared=cfg.shared_trunk, encoder=cfg.encoder)
    if method.pretrain_bc and checkpoint is None:
        assert demos is not None
        _fit_bc(cfg, agent, demos, generator, out)  # a resumed run has these weights already
    learner_config = LearnerConfig(cfg.lr, cfg.epochs, cfg.minibatches, cfg.value_coef,
                                   cfg.entropy_coef, cfg.max_grad_norm)
    if cfg.learner == "ppo":
        learner = make_ppo(agent.policy, learner_config, generator, cfg.clip)
    else:
        learner = make_policy_gradient(cfg.learner, agent.policy, learner_config, generator)
    reward_model = make_reward_model(cfg, method, envs.single_observation_space,
                                     envs.single_action_space, generator)
    expert = (demos.observations, demos.actions) if demos is not None else None
    settings = LoopSettings(cfg.iterations, cfg.n_steps, cfg.gamma, cfg.gae_lambda,
                            cfg.normalize_reward, cfg.freeze_obs_norm_at, cfg.bc_batch)
    loop = OnPolicyLoop(envs, agent, learner, reward_model, schedule_for(cfg, method), expert,
                        settings, rng, generator, cfg.seed)
    if checkpoint is not None:
        loop.load_state_dict(checkpoint)

    def log(row: dict[str, Any]) -> None:
        # Row first, then checkpoint: a kill in between re-runs (and re-logs) the iteration.
        logger.log(row)
        save_checkpoint(out / CHECKPOINT, loop.state_dict())
        if on_iteration is not None:
            on_iteration(row)

    loop.run(log)
    envs.close()
    return agent, loop.env_steps


def make_reward_model(cfg: TrainConfig, method: Method, observation_space: Any,
                      action_space: Any, generator: torch.Generator) -> Any:
    """The reward model a method names, built from the run's settings."""
    obs_dim, act_dim, discrete = space_dims(observation_space, action_space)
    categories = obs_categories(observation_space)
    grid = grid_shape(observation_space) if cfg.encoder == "conv" else None

    def discriminator() -> GAILDiscriminator:
        config = DiscriminatorConfig(cfg.disc_hidden, cfg.disc_lr, cfg.disc_batch,
                                     cfg.grad_penalty, cfg.disc_warmup_iterations,
                                     cfg.disc_warmup_epochs, cfg.disc_epochs)
        if cfg.critic == "wasserstein":
            return WassersteinCritic(obs_dim, act_dim, discrete, config, generator,
                                     cfg.imitation_coef, not cfg.frozen_discriminator,
                                     categories, grid)
        return GAILDiscriminator(obs_dim, act_dim, discrete, config, generator,
                                 trainable=not cfg.frozen_discriminator,
                                 obs_categories=categories, grid=grid)

    def red() -> RED:
        return RED(obs_dim, act_dim, discrete,
                   REDConfig(cfg.red_hidden, cfg.red_out_dim, cfg.red_sigma,
                             epochs=cfg.red_epochs), generator)

    if method.reward == "gail":
        return discriminator()
    if method.reward == "red":
        return red()
    if method.reward == "sail":
        return SAIL(discriminator(), red())
    return EnvReward()


def _fit_bc(cfg: TrainConfig, agent: Agent, demos: Demonstrations, generator: torch.Generator,
            out: Path, on_epoch: Callable[[dict[str, float]], None] | None = None) -> None:
    """Supervised BC of ``agent`` on ``demos``; writes ``bc_history.csv``.

    BC never sees its own states, so the filter is fitted to the training demos and then
    frozen: the policy acts with exactly the transform it was trained on (and, for
    bc-pretrain-gail, keeps it for the GAIL phase).
    """
    train_rows, val_rows = split_train_val(demos.n_episodes, demos.episode_lengths,
                                           cfg.bc_val_fraction)
    agent.normalizer.update(demos.observations[train_rows])
    agent.normalizer.frozen = True
    obs = agent.normalize_flat(demos.observations)
    history: list[dict[str, float]] = []

    def record(rec: dict[str, float]) -> None:
        history.append(rec)
        if on_epoch is not None:
            on_epoch(rec)

    train_bc(agent.policy, obs, demos.actions, train_rows, val_rows,
             BCConfig(cfg.bc_epochs, cfg.bc_batch, cfg.bc_lr, cfg.max_grad_norm,
                      cfg.bc_patience), generator, record)

    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=["epoch", "train_loss", "val_loss"])
            writer.writeheader()
            writer.writerows(history)

    write_atomic(out / "bc_history.csv", write)


def _run_bc(cfg: TrainConfig, demos: Demonstrations | None, generator: torch.Generator,
            logger: MetricsLogger, on_iteration: Callable[[dict[str, Any]], None] | None,
            out: Path) -> Agent:
    assert demos is not None
    agent = Agent.for_spaces(*_spaces(cfg.env), shared=cfg.shared_trunk, encoder=cfg.encoder)

    def on_epoch(rec: dict[str, float]) -> None:
        row = {"iteration": rec["epoch"], "env_steps": 0, "bc_loss": rec["train_loss"],
               "alpha": 1.0}
        logger.log(row)
        if on_iteration is not None:
            on_iteration({**row, "val_loss": rec["val_loss"]})

    _fit_bc(cfg, agent, demos, generator, out, on_epoch)
    return agent
