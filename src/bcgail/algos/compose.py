"""What each method puts in the loop's two seams, built from a run's settings: its reward
model (seam 1), and its alpha schedule with the BC term it weights (seam 2). The
pipeline (:mod:`bcgail.pipeline.training`) only composes what these return."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch

from bcgail.algos.bc import BCTerm, ExpertInputs
from bcgail.algos.registry import Method
from bcgail.config import GRID_ENCODERS, TrainConfig
from bcgail.nets.policy import grid_shape, image_shape, obs_categories, space_dims
from bcgail.rewards.base import EnvReward, Pairs
from bcgail.rewards.gail import DiscriminatorConfig, GAILDiscriminator
from bcgail.rewards.log_d import LogDReward
from bcgail.rewards.potential import PotentialShaping
from bcgail.rewards.red import RED, SAIL, REDConfig
from bcgail.rewards.wasserstein import WassersteinCritic
from bcgail.schedules import AlphaSchedule, Constant, HalfLife, HalfLifeSteps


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


def bc_term_factory(batch_size: int, generator: torch.Generator
                    ) -> Callable[[float, Pairs], BCTerm]:
    """The loop's extra-loss factory for the paper's method: ``alpha * L_BC`` on fresh
    expert minibatches of ``batch_size`` (states through the agent's filter)."""

    kept: list[ExpertInputs] = []  # the inputs of the last expert pairs seen

    def make(alpha: float, expert: Pairs) -> BCTerm:
        # The loop hands over the same pairs while the agent's filter is static: their
        # inputs are made once, not every iteration.
        if not kept or kept[0].obs is not expert.obs:
            kept[:] = [ExpertInputs(expert.obs)]
        return BCTerm(kept[0], expert.actions, alpha, batch_size, generator)

    return make


def make_reward_model(cfg: TrainConfig, method: Method, observation_space: Any,
                      action_space: Any, generator: torch.Generator) -> Any:
    """The reward model a method names, built from the run's settings."""
    obs_dim, act_dim, discrete = space_dims(observation_space, action_space)
    categories = obs_categories(observation_space)
    disc_encoder = cfg.encoder if cfg.disc_encoder is None else cfg.disc_encoder
    grid = grid_shape(observation_space) if disc_encoder in GRID_ENCODERS else None
    egocentric = disc_encoder == "ego"
    lookup = disc_encoder == "ego-mlp"
    action_head = cfg.disc_action_input == "head"
    state_only = cfg.disc_action_input == "none"

    def discriminator() -> GAILDiscriminator:
        config = DiscriminatorConfig(hidden=cfg.disc_hidden, lr=cfg.disc_lr,
                                     batch_size=cfg.disc_batch, grad_penalty=cfg.grad_penalty,
                                     warmup_iterations=cfg.disc_warmup_iterations,
                                     warmup_epochs=cfg.disc_warmup_epochs,
                                     epochs=cfg.disc_epochs, replay=cfg.disc_replay)
        if cfg.critic == "wasserstein":
            if lookup:  # prepare refuses it with an error line; never build another net
                raise ValueError("the Wasserstein critic has no lookup (ego-mlp) form")
            return WassersteinCritic(obs_dim, act_dim, discrete, config, generator,
                                     cfg.imitation_coef, not cfg.frozen_discriminator,
                                     categories, grid, action_head=action_head,
                                     action_negatives=cfg.critic_action_negatives,
                                     centre=cfg.critic_centre, state_only=state_only,
                                     egocentric=egocentric)
        kwargs: dict[str, Any] = dict(
            trainable=not cfg.frozen_discriminator, obs_categories=categories, grid=grid,
            image=image_shape(observation_space), cnn=cfg.cnn or "small",
            action_head=action_head, state_only=state_only, egocentric=egocentric,
            lookup=lookup)
        if kwargs["image"] is not None:
            kwargs.update(hide_rows=cfg.disc_hide_rows,
                          shift_pad=cfg.disc_shift_pad if cfg.disc_augment == "shift" else 0,
                          spectral_norm=cfg.disc_spectral_norm)
        if cfg.critic == "potential":
            del kwargs["state_only"]  # always: a potential is a function of the state
            return PotentialShaping(obs_dim, act_dim, discrete, config, generator,
                                    cfg.gamma, cfg.imitation_coef, **kwargs)
        # GAIL's discriminator (bce, logd) trains on the run's device; the other critics
        # and RED on the CPU.
        device = resolve_device(cfg.device)
        if cfg.critic == "logd":
            return LogDReward(obs_dim, act_dim, discrete, config, generator,
                              cfg.imitation_coef, device=device, **kwargs)
        return GAILDiscriminator(obs_dim, act_dim, discrete, config, generator,
                                 device=device, **kwargs)

    def red() -> RED:
        return RED(obs_dim, act_dim, discrete,
                   REDConfig(hidden=cfg.red_hidden, out_dim=cfg.red_out_dim,
                             sigma=cfg.red_sigma, epochs=cfg.red_epochs), generator)

    if method.reward == "gail":
        return discriminator()
    if method.reward == "red":
        return red()
    if method.reward == "sail":
        return SAIL(discriminator(), red())
    if method.reward == "env":
        return EnvReward()
    if method.reward == "none":
        raise ValueError(f"{method.name} is supervised: it has no reward model and never "
                         "runs the loop")
    raise ValueError(f"{method.name}: unknown reward {method.reward!r}")


def resolve_device(device: str) -> torch.device:
    """The torch device a config's ``device`` names ("auto": cuda when available)."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(device)
