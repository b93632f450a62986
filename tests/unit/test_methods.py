"""Each method's reward names one reward model, built explicitly; no value falls through."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
import torch

from bcgail.algos.registry import METHODS, REWARDS, Method
from bcgail.config import TrainConfig
from bcgail.rewards.base import EnvReward
from bcgail.rewards.gail import GAILDiscriminator
from bcgail.rewards.red import RED, SAIL
from bcgail.pipeline.training import make_reward_model

OBS = gym.spaces.Box(-np.inf, np.inf, (3,), np.float32)
ACT = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
MODELS = {"env": EnvReward, "gail": GAILDiscriminator, "red": RED, "sail": SAIL}


@pytest.mark.parametrize("name", sorted(METHODS))
def test_each_method_gets_the_reward_model_it_names(name: str) -> None:
    method = METHODS[name]

    def build() -> object:
        return make_reward_model(TrainConfig(algo=name), method, OBS, ACT, torch.Generator())

    if method.reward == "none":
        assert method.supervised
        with pytest.raises(ValueError, match="supervised"):
            build()
    else:
        assert type(build()) is MODELS[method.reward]


def test_an_unknown_reward_is_refused_where_the_method_is_made() -> None:
    assert set(REWARDS) == {*MODELS, "none"}
    with pytest.raises(ValueError, match="unknown reward 'envv'"):
        Method("x", "envv", False, False, False, "a typo")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="supervised methods only"):
        Method("x", "none", False, False, False, "no reward, yet runs the loop")


def test_make_reward_model_raises_on_a_reward_it_does_not_know() -> None:
    method = dataclasses.replace(METHODS["gail"])
    object.__setattr__(method, "reward", "envv")  # past the check, as a stale pickle might be
    with pytest.raises(ValueError, match="unknown reward 'envv'"):
        make_reward_model(TrainConfig(), method, OBS, ACT, torch.Generator())
