"""Frame-stacked pixel demonstrations (CarRacingFast-v0): single frames on disk, stacks in
memory, and one clean error for files that do not fit the env."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import bcgail.envs  # noqa: F401 - registers the ids
from bcgail.data.demonstrations import (Demonstrations, check_fits_env, load_demos, save_demos,
                                        stack_frames)
from bcgail.errors import UserError
from tests.conftest import assert_clean_error, bcgail

ID = "CarRacingFast-v0"


def test_stack_frames_restarts_at_each_episode() -> None:
    frames = np.arange(1, 6, dtype=np.uint8)[:, None, None]  # frames 1..5, 1x1 pixels
    stacks = stack_frames(frames, np.array([3, 2]), 3)[..., 0, 0]
    assert stacks.tolist() == [[0, 0, 1], [0, 1, 2], [1, 2, 3],  # episode 1
                               [0, 0, 4], [0, 4, 5]]  # episode 2 starts from zeros


def pixel_demos(lengths: tuple[int, ...] = (3, 5), stack: int = 4, size: int = 96,
                env_id: str = ID) -> Demonstrations:
    """Random frames stacked as the env stacks them, with random actions."""
    rng = np.random.default_rng(0)
    t = sum(lengths)
    frames = rng.integers(0, 256, (t, size, size), dtype=np.uint8)
    lengths_arr = np.array(lengths, np.int64)
    meta = {"env_id": env_id, "frame_stack": stack,
            "observation_space": {"type": "Box", "shape": [stack, size, size]},
            "action_space": {"type": "Box", "shape": [3]}, "source": {"kind": "test"}}
    return Demonstrations(stack_frames(frames, lengths_arr, stack),
                          rng.uniform(0, 1, (t, 3)).astype(np.float32), lengths_arr,
                          np.zeros(len(lengths)), np.zeros(len(lengths), bool), meta)


def env_spaces() -> tuple[gym.Space, gym.Space]:
    env = gym.make(ID)
    return env.observation_space, env.action_space


def test_round_trip_stores_single_frames(tmp_path: Path) -> None:
    demos = pixel_demos()
    path = tmp_path / "d.npz"
    save_demos(demos, path)
    with np.load(path) as npz:
        assert npz["observations"].shape == (8, 96, 96)  # one frame per transition
        assert json.loads(str(npz["metadata"]))["frame_stack"] == 4
    loaded = load_demos(path)
    assert loaded.observations.dtype == np.uint8
    assert np.array_equal(loaded.observations, demos.observations)
    check_fits_env(loaded, ID, *env_spaces())
    assert loaded.episodes([1]).observations.shape == (5, 4, 96, 96)


def test_save_refuses_stacks_that_are_not_consecutive_frames(tmp_path: Path) -> None:
    demos = pixel_demos()
    demos.observations[4, 1] = 7  # an older slot that is not the previous frame
    with pytest.raises(UserError, match="not stacks of consecutive frames"):
        save_demos(demos, tmp_path / "d.npz")


def write_raw(path: Path, frames: np.ndarray, meta_changes: dict) -> Path:
    """A demos file written directly (bypassing save_demos' checks)."""
    demos = pixel_demos()
    meta = {"format": "bcgail.demos", "version": 1, **demos.metadata, **meta_changes}
    np.savez_compressed(path, observations=frames, actions=demos.actions,
                        episode_lengths=demos.episode_lengths,
                        episode_returns=demos.episode_returns,
                        episode_terminated=demos.episode_terminated,
                        metadata=np.array(json.dumps(meta)))
    return path


@pytest.mark.parametrize("frames,meta,fragment", [
    (np.zeros((8, 96, 96), np.float32), {}, "must store uint8 frames"),
    (np.zeros((8, 4, 96, 96), np.uint8), {}, "must store uint8 frames"),  # stacks on disk
    (np.zeros((8, 96, 96), np.uint8), {"frame_stack": "4"}, "frame_stack must be an integer"),
    (np.zeros((8, 64, 64), np.uint8), {}, "does not match observations"),
])
def test_bad_frame_files_give_one_error_line(tmp_path: Path, frames: np.ndarray, meta: dict,
                                             fragment: str) -> None:
    path = write_raw(tmp_path / "bad.npz", frames, meta)
    with pytest.raises(UserError, match=fragment):
        load_demos(path)
    assert_clean_error(bcgail("demos", "info", str(path)), fragment)


@pytest.mark.parametrize("demos,fragment", [
    (pixel_demos(size=64), "do not fit CarRacingFast-v0"),  # wrong frame size
    (pixel_demos(stack=3), "do not fit CarRacingFast-v0"),  # wrong stack depth
    (pixel_demos(env_id="CarRacing-v3"), "are for CarRacing-v3"),  # the other CarRacing
])
def test_demos_that_do_not_fit_the_env(demos: Demonstrations, fragment: str) -> None:
    with pytest.raises(UserError, match=fragment):
        check_fits_env(demos, ID, *env_spaces())


def test_float_stacks_do_not_fit_the_pixel_env() -> None:
    demos = pixel_demos()
    demos.metadata.pop("frame_stack")
    demos.observations = demos.observations.astype(np.float32)
    with pytest.raises(UserError, match="observations are float32"):
        check_fits_env(demos, ID, *env_spaces())


def test_train_refuses_other_carracing_demos_with_one_line(tmp_path: Path) -> None:
    path = tmp_path / "other.npz"
    save_demos(pixel_demos(env_id="CarRacing-v3"), path)
    proc = bcgail("train", "--algo", "bc", "--env", ID, "--demos", str(path),
                  "--out", str(tmp_path / "run"))
    assert_clean_error(proc, "are for CarRacing-v3")
    assert not (tmp_path / "run").exists()


def test_collect_refuses_pursuit_on_other_envs(tmp_path: Path) -> None:
    proc = bcgail("demos", "collect", "--planner", "pursuit", "--env", "CartPole-v1",
                  "--episodes", "1", "--out", str(tmp_path / "d.npz"))
    assert_clean_error(proc, "--planner pursuit drives CarRacingFast-v0")
    assert not (tmp_path / "d.npz").exists()
