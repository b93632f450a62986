"""The demonstrations format: round trip and every refusal."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from bcgail.data.demonstrations import (ARRAY_KEYS, Demonstrations, check_fits_env, load_demos,
                                        save_demos)
from bcgail.errors import UserError


def write_raw(path: Path, arrays: dict, allow_pickle: bool = False) -> Path:
    with open(path, "wb") as f:
        np.savez(f, **arrays, allow_pickle=allow_pickle)
    return path


def raw_arrays(demos_file: Path) -> dict:
    with np.load(demos_file, allow_pickle=False) as npz:
        return {k: npz[k] for k in npz.files}


def test_round_trip_keeps_every_array_and_the_metadata(pendulum_demos_file: Path,
                                                       tmp_path: Path) -> None:
    demos = load_demos(pendulum_demos_file)
    assert demos.n_episodes == 4
    assert demos.observations.shape == (int(demos.episode_lengths.sum()), 3)
    save_demos(demos, tmp_path / "copy.npz")
    again = load_demos(tmp_path / "copy.npz")
    for key in ARRAY_KEYS:
        np.testing.assert_array_equal(getattr(again, key), getattr(demos, key))
        assert getattr(again, key).dtype == getattr(demos, key).dtype
    assert again.metadata == demos.metadata
    assert again.metadata["env_id"] == "Pendulum-v1"


def test_first_selects_whole_episodes(cartpole_demos_file: Path) -> None:
    demos = load_demos(cartpole_demos_file)
    two = demos.first(2)
    assert two.n_episodes == 2
    assert len(two.observations) == int(demos.episode_lengths[:2].sum())
    np.testing.assert_array_equal(two.observations, demos.observations[:len(two.observations)])
    with pytest.raises(UserError, match="holds only 8"):
        demos.first(9)


def corrupt(arrays: dict, key: str, value) -> dict:
    out = dict(arrays)
    if value is None:
        del out[key]
    else:
        out[key] = value
    return out


def meta_with(arrays: dict, **changes) -> np.ndarray:
    meta = json.loads(str(arrays["metadata"]))
    meta.update(changes)
    return np.array(json.dumps(meta))


@pytest.mark.parametrize("name, change, message", [
    ("missing key", lambda a: corrupt(a, "actions", None), "missing keys"),
    ("float16 obs", lambda a: corrupt(a, "observations", a["observations"].astype(np.float16)),
     "float32"),
    ("1-d obs", lambda a: corrupt(a, "observations", a["observations"][:, 0].copy()), "shape"),
    ("int actions", lambda a: corrupt(a, "actions", a["actions"].astype(np.int64)), "actions"),
    ("NaN obs", lambda a: corrupt(a, "observations", np.where(
        np.arange(len(a["observations"]))[:, None] == 5, np.nan, a["observations"]
    ).astype(np.float32)), "NaN"),
    ("inf return", lambda a: corrupt(a, "episode_returns",
                                     np.full_like(a["episode_returns"], np.inf)), "NaN"),
    ("lengths do not sum", lambda a: corrupt(a, "episode_lengths", a["episode_lengths"] + 1),
     "do not split"),
    ("zero-length episode", lambda a: corrupt(a, "episode_lengths", np.concatenate(
        [[0], a["episode_lengths"][:-1], [a["episode_lengths"][-1]]]).astype(np.int64)),
     "do not split"),
    ("returns per episode", lambda a: corrupt(a, "episode_returns", a["episode_returns"][:-1]),
     "episode_returns"),
    ("fewer actions", lambda a: corrupt(a, "actions", a["actions"][:-1]), "actions"),
    ("bad json", lambda a: corrupt(a, "metadata", np.array("{not json")), "JSON"),
    ("wrong format", lambda a: corrupt(a, "metadata", meta_with(a, format="other")), "format"),
    ("no env id", lambda a: corrupt(a, "metadata", meta_with(a, env_id=None)), "env_id"),
    ("space mismatch", lambda a: corrupt(a, "metadata", meta_with(
        a, observation_space={"type": "Box", "shape": [4]})), "observation_space"),
])
def test_load_refuses_malformed_files(pendulum_demos_file: Path, tmp_path: Path, name: str,
                                      change, message: str) -> None:
    path = write_raw(tmp_path / "bad.npz", change(raw_arrays(pendulum_demos_file)))
    with pytest.raises(UserError, match=message):
        load_demos(path)


def test_load_refuses_pickled_objects_without_running_them(pendulum_demos_file: Path,
                                                           tmp_path: Path) -> None:
    marker = tmp_path / "pwned"

    class Payload:
        def __reduce__(self):
            return (Path.touch, (marker,))

    arrays = raw_arrays(pendulum_demos_file)
    arrays["metadata"] = np.array([Payload()], dtype=object)
    path = write_raw(tmp_path / "evil.npz", arrays, allow_pickle=True)
    with pytest.raises(UserError):
        load_demos(path)
    assert not marker.exists()


@pytest.mark.parametrize("content, message", [(b"", "is empty"),
                                              (b"not a zip at all", "not an .npz"),
                                              (b"PK\x03\x04truncated", "not a readable")])
def test_load_refuses_non_npz_bytes(tmp_path: Path, content: bytes, message: str) -> None:
    path = tmp_path / "junk.npz"
    path.write_bytes(content)
    with pytest.raises(UserError, match=message):
        load_demos(path)


def test_load_refuses_missing_file_and_directory(tmp_path: Path) -> None:
    with pytest.raises(UserError, match="does not exist"):
        load_demos(tmp_path / "nope.npz")
    with pytest.raises(UserError, match="not a file"):
        load_demos(tmp_path)


def test_check_fits_env(pendulum_demos_file: Path) -> None:
    demos = load_demos(pendulum_demos_file)
    env = gym.make("Pendulum-v1")
    check_fits_env(demos, "Pendulum-v1", env.observation_space, env.action_space)
    other = gym.make("CartPole-v1")
    with pytest.raises(UserError, match="are for Pendulum-v1"):
        check_fits_env(demos, "CartPole-v1", other.observation_space, other.action_space)
    wrong = Demonstrations(demos.observations, demos.actions, demos.episode_lengths,
                           demos.episode_returns, demos.episode_terminated,
                           {**demos.metadata, "env_id": "MountainCarContinuous-v0"})
    mc = gym.make("MountainCarContinuous-v0")
    with pytest.raises(UserError, match="do not fit"):
        check_fits_env(wrong, "MountainCarContinuous-v0", mc.observation_space, mc.action_space)


def test_float64_arrays_load_as_float32_with_a_note(pendulum_demos_file: Path, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture) -> None:
    arrays = raw_arrays(pendulum_demos_file)
    arrays["observations"] = arrays["observations"].astype(np.float64)
    arrays["actions"] = arrays["actions"].astype(np.float64)
    demos = load_demos(write_raw(tmp_path / "f64.npz", arrays))
    want = load_demos(pendulum_demos_file)
    assert demos.observations.dtype == np.float32 and demos.actions.dtype == np.float32
    assert np.array_equal(demos.observations, want.observations)
    assert capsys.readouterr().err.count("are float64; cast to float32") == 2
