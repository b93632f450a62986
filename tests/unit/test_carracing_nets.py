"""The CNNs for pixel observations (CarRacingFast-v0): no observation filter, uint8 kept
end to end, the rollout snapshot, the discriminator's image path and a short bc-gail run."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

import bcgail.envs  # noqa: F401 - registers CarRacingFast-v0
from bcgail.algos.bc import BCTerm
from bcgail.envs import make_vec_env
from bcgail.learners.rollout import RolloutCollector
from bcgail.nets.agent import Agent
from bcgail.nets.cnn import ImagePairNet, ImagePairRows, PatchConv
from bcgail.nets.policy import image_shape, obs_categories
from bcgail.rewards.base import Pairs
from bcgail.rewards.gail import DiscriminatorConfig, GAILDiscriminator
from tests.conftest import assert_clean_error, assert_snapshot_matches, bcgail

ID = "CarRacingFast-v0"
SHAPE = (4, 96, 96)
OBS_SPACE = gym.spaces.Box(0, 255, SHAPE, np.uint8)
ACT_SPACE = gym.spaces.Box(np.array([-1, 0, 0], np.float32), np.array([1, 1, 1], np.float32))


def frames(n: int, seed: int = 0) -> np.ndarray:
    """``n`` random uint8 frame stacks."""
    return np.random.default_rng(seed).integers(0, 256, (n, *SHAPE), dtype=np.uint8)


def test_image_spaces_are_detected_and_never_filtered() -> None:
    assert image_shape(OBS_SPACE) == SHAPE
    assert obs_categories(OBS_SPACE) is None  # pixels are intensities, not object ids
    assert image_shape(gym.spaces.Box(0, 7, (8, 8), np.int8)) is None  # the Key-Door grid
    agent = Agent.for_spaces(OBS_SPACE, ACT_SPACE)
    assert not agent.normalizer.enabled and agent.policy.encoder == "cnn"
    obs = frames(3)
    assert agent.normalizer(obs) is obs  # uint8 passes through, no float copy
    flat = agent.normalize_flat(obs)
    assert flat.dtype == np.uint8 and np.shares_memory(flat, obs)
    agent.normalizer.update(obs.astype(np.float32) * 100)  # disabled: statistics untouched
    assert agent.normalizer(obs) is obs and agent.normalizer.rms.count < 1


def test_rollout_stores_uint8_once() -> None:
    envs = make_vec_env(ID, 2, 0)
    agent = Agent.for_spaces(envs.single_observation_space, envs.single_action_space)
    collector = RolloutCollector(envs, agent.normalizer, 4, np.random.default_rng(0), seed=0)
    r = collector.collect(agent.policy.snapshot())
    envs.close()
    assert r.obs.dtype == np.uint8 and r.obs.shape == (4, 2, *SHAPE)
    assert r.raw_obs is r.obs  # one buffer: the filter is off for pixels
    assert r.obs[1:].any()  # real frames were stored


@pytest.mark.parametrize("size", ["small", "authors"])
def test_cnn_snapshot_matches_torch_policy(size: str) -> None:
    torch.manual_seed(0)
    agent = Agent.for_spaces(OBS_SPACE, ACT_SPACE, cnn=size)
    with torch.no_grad():
        agent.policy.log_std.fill_(-0.5)
    assert_snapshot_matches(agent, frames(5).reshape(5, -1))
    # evaluate (the learners' one-pass path) gives what the two separate calls give
    x, a = torch.from_numpy(frames(4, 1).reshape(4, -1)), torch.rand(4, 3)
    with torch.no_grad():
        logp, ent, v = agent.policy.evaluate(x, a)
        logp2, ent2 = agent.policy.log_prob_entropy(x, a)
        torch.testing.assert_close(logp, logp2)
        torch.testing.assert_close(ent, ent2)
        torch.testing.assert_close(v, agent.policy.value(x))
    # saved and loaded: the same nets (policy.pt is weights only)
    again = Agent.from_state_dict(agent.state_dict())
    assert again.policy.cnn == size and not again.normalizer.enabled
    with torch.no_grad():
        torch.testing.assert_close(again.policy.value(x), agent.policy.value(x))


def test_patch_conv_is_a_strided_convolution() -> None:
    torch.manual_seed(0)
    patch = PatchConv(4, 8, 4, scale=1 / 255)
    conv = torch.nn.Conv2d(4, 8, 4, 4)
    with torch.no_grad():
        conv.weight.copy_(patch.weight)
        patch.bias.normal_()
        conv.bias.copy_(patch.bias)
    x = torch.from_numpy(frames(3))
    torch.testing.assert_close(patch(x), conv(x.float() / 255), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("size", ["small", "authors"])
def test_image_discriminator_trains_on_uint8_pairs(size: str) -> None:
    gen = torch.Generator().manual_seed(0)
    cfg = DiscriminatorConfig(batch_size=8, epochs=1, warmup_iterations=0)
    disc = GAILDiscriminator(int(np.prod(SHAPE)), 3, False, cfg, gen, image=SHAPE, cnn=size)
    expert_obs = frames(24, 1)
    expert = Pairs(expert_obs.reshape(24, -1), np.zeros((24, 3), np.float32))
    policy = Pairs(frames(16, 2).reshape(16, -1), np.ones((16, 3), np.float32))
    metrics = disc.update(policy, expert, 0)
    assert np.isfinite(metrics["disc_loss"])
    rows = disc._expert_cache[1]
    assert isinstance(rows, ImagePairRows) and len(rows) == 24
    if size == "authors":
        # full frames: the uint8 pixels themselves, not a float copy
        assert rows.states.dtype == torch.uint8
        assert np.shares_memory(rows.states.numpy(), expert_obs)
    else:
        assert rows.states.dtype == torch.float32 and rows.states.shape == (24, 4 * 24 * 24)
    reward = disc.reward(policy, np.zeros(16, np.float32))
    assert reward.shape == (16,) and np.isfinite(reward).all()
    # the net's rows: scaled pixels (block means for small) then the action
    x = rows[torch.arange(2)]
    assert x.shape[1] == ImagePairNet(SHAPE, 3, 100, size).state_dim + 3
    assert 0 <= float(x[:, :-3].min()) and float(x[:, :-3].max()) <= 1


def test_bc_term_keeps_expert_pixels_uint8() -> None:
    obs = frames(10).reshape(10, -1)
    term = BCTerm(obs, np.zeros((10, 3), np.float32), 0.5, 4, torch.Generator())
    x = term.inputs.tensor
    assert x.dtype == torch.uint8 and np.shares_memory(x.numpy(), obs)
    agent = Agent.for_spaces(OBS_SPACE, ACT_SPACE)
    assert torch.isfinite(term(agent.policy))


def test_short_bc_gail_run_on_pixels(tmp_path: Path) -> None:
    from bcgail.data.demonstrations import save_demos
    from tests.unit.test_carracing_demos import pixel_demos

    # Random frames stand in for the expert's laps (built from their recipe, 80 s): this
    # checks the run's mechanics, not what it learns.
    save_demos(pixel_demos(lengths=(40, 60)), tmp_path / "pixels.npz")
    out = tmp_path / "run"
    proc = bcgail("train", "--algo", "bc-gail", "--env", ID, "--steps", "128", "--n-envs",
                  "2", "--n-steps", "32", "--n-demos", "2", "--eval-episodes", "1",
                  "--demos", str(tmp_path / "pixels.npz"),
                  "--no-tensorboard", "--quiet", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    config = json.loads((out / "config.json").read_text())
    assert config["cnn"] == "small" and config["disc_warmup_iterations"] == 0
    assert (config["epochs"], config["minibatches"], config["clip"]) == (4, 4, 0.1)
    rows = (out / "metrics.csv").read_text().strip().splitlines()
    assert len(rows) == 3  # header and 2 iterations
    final = json.loads((out / "final.json").read_text())
    assert np.isfinite(final["return_mean"])
    agent = Agent.load(out / "policy.pt")
    assert agent.policy.encoder == "cnn" and not agent.normalizer.enabled


@pytest.mark.parametrize("args, fragment", [
    (["--env", "Pendulum-v1", "--cnn", "small"], "--cnn applies to uint8 image"),
    (["--env", ID, "--encoder", "conv"], "--encoder conv is for grids"),
    (["--env", ID, "--algo", "red"], "--algo red has no image network"),
    (["--env", ID, "--critic", "wasserstein"], "--critic wasserstein has no image network"),
    (["--env", ID, "--set", "disc_action_input=none"], "disc_action_input=none has no image"),
])
def test_image_settings_refused(tmp_path: Path, args: list[str], fragment: str) -> None:
    full = ["train", "--algo", "gail", "--steps", "64", "--n-demos", "1", *args]
    proc = bcgail(*full, "--out", str(tmp_path / "run"))
    assert_clean_error(proc, fragment)
    assert not (tmp_path / "run").exists()


def test_validation_loss_in_chunks_equals_the_one_pass_loss() -> None:
    from bcgail.algos.bc import bc_loss, validation_loss
    from bcgail.nets.policy import ActorCritic

    torch.manual_seed(0)
    policy = ActorCritic(6, 2, False)
    obs, actions = torch.randn(1000, 6), torch.randn(1000, 2)
    with torch.no_grad():
        whole = float(bc_loss(policy, obs, actions))
    assert validation_loss(policy, obs, actions) == whole  # one chunk: the same pass
    assert validation_loss(policy, obs, actions, chunk=64) == pytest.approx(whole, rel=1e-5)
