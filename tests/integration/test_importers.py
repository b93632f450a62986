"""Importers, each tested on a real file of its kind built here: a local Minari dataset, an
imitation-library trajectory folder and a Stable-Baselines3 model zip."""

from __future__ import annotations

import os
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from bcgail.data.demonstrations import load_demos
from bcgail.data.importers import _require
from bcgail.errors import UserError
from tests.conftest import bcgail, pendulum_controller


def controller_episodes(n: int) -> list[dict]:
    env = gym.make("Pendulum-v1")
    episodes = []
    for k in range(n):
        obs, _ = env.reset(seed=100 + k)
        o, a, r = [obs], [], []
        done, term = False, False
        while not done:
            act = pendulum_controller(obs)
            obs, rew, term, trunc, _ = env.step(act)
            o.append(obs), a.append(act), r.append(rew)
            done = term or trunc
        episodes.append({"obs": np.array(o, np.float32), "acts": np.array(a, np.float32),
                         "rews": np.array(r, np.float64), "terminal": term, "trunc": not term})
    return episodes


def assert_matches(path: Path, episodes: list[dict]) -> None:
    demos = load_demos(path)
    assert demos.n_episodes == len(episodes)
    np.testing.assert_allclose(demos.observations,
                               np.concatenate([e["obs"][:-1] for e in episodes]), rtol=1e-6)
    np.testing.assert_allclose(demos.actions, np.concatenate([e["acts"] for e in episodes]),
                               rtol=1e-6)
    np.testing.assert_allclose(demos.episode_returns, [e["rews"].sum() for e in episodes],
                               rtol=1e-5)
    assert demos.metadata["env_id"] == "Pendulum-v1"
    assert demos.metadata["random_return"]["episodes"] == 2


def test_minari_dataset_by_id_and_by_folder(tmp_path: Path) -> None:
    import minari
    from minari.data_collector import EpisodeBuffer

    root = tmp_path / "minari"
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        episodes = controller_episodes(3)
        buffers = [EpisodeBuffer(id=i, observations=e["obs"], actions=e["acts"],
                                 rewards=e["rews"], terminations=np.zeros(200, bool),
                                 truncations=np.arange(200) == 199)
                   for i, e in enumerate(episodes)]
        minari.create_dataset_from_buffers("pendulum/expert-v0", buffers, env="Pendulum-v1",
                                           algorithm_name="swing-up controller")
    finally:
        del os.environ["MINARI_DATASETS_PATH"]
    env = {"MINARI_DATASETS_PATH": str(root)}
    out = tmp_path / "from-id.npz"
    proc = bcgail("demos", "import", "--minari", "pendulum/expert-v0", "--out", str(out),
                  "--random-episodes", "2", env=env)
    assert proc.returncode == 0, proc.stderr
    assert "3 episodes, 600 transitions" in proc.stdout
    assert_matches(out, episodes)
    out2 = tmp_path / "from-folder.npz"
    proc = bcgail("demos", "import", "--minari", str(root / "pendulum" / "expert-v0"),
                  "--out", str(out2), "--random-episodes", "2")
    assert proc.returncode == 0, proc.stderr
    assert_matches(out2, episodes)
    bad = bcgail("demos", "import", "--minari", "pendulum/missing-v0", "--out",
                 str(tmp_path / "x.npz"), env=env)
    assert bad.returncode == 2 and bad.stderr.startswith("error: cannot read Minari")
    wrong_env = bcgail("demos", "import", "--minari", "pendulum/expert-v0", "--env",
                       "CartPole-v1", "--out", str(tmp_path / "y.npz"), env=env)
    assert wrong_env.returncode == 2 and "error:" in wrong_env.stderr
    assert not (tmp_path / "x.npz").exists() and not (tmp_path / "y.npz").exists()


def test_imitation_trajectory_folder(tmp_path: Path) -> None:
    import datasets
    episodes = controller_episodes(2)
    # The layout of imitation.data.serialize.save: one row per trajectory.
    table = datasets.Dataset.from_dict({
        "obs": [e["obs"] for e in episodes], "acts": [e["acts"] for e in episodes],
        "infos": [["{}"] * len(e["acts"]) for e in episodes],
        "terminal": [e["terminal"] for e in episodes], "rews": [e["rews"] for e in episodes]})
    folder = tmp_path / "trajs"
    table.save_to_disk(str(folder))
    out = tmp_path / "d.npz"
    proc = bcgail("demos", "import", "--imitation", str(folder), "--env", "Pendulum-v1",
                  "--out", str(out), "--random-episodes", "2")
    assert proc.returncode == 0, proc.stderr
    assert_matches(out, episodes)
    pickled = tmp_path / "old.pkl"
    pickled.write_bytes(b"\x80\x04N.")
    proc = bcgail("demos", "import", "--imitation", str(pickled), "--env", "Pendulum-v1",
                  "--out", str(tmp_path / "p.npz"))
    assert proc.returncode == 2 and "can run code" in proc.stderr
    proc = bcgail("demos", "import", "--imitation", str(folder), "--out", str(tmp_path / "q.npz"))
    assert proc.returncode == 2 and "needs --env" in proc.stderr


def test_sb3_model_rolled_out(tmp_path: Path) -> None:
    import stable_baselines3 as sb3
    model = sb3.PPO("MlpPolicy", "Pendulum-v1", seed=0, device="cpu")
    zip_path = tmp_path / "ppo.zip"
    model.save(zip_path)
    out = tmp_path / "d.npz"
    proc = bcgail("demos", "collect", "--sb3", str(zip_path), "--algo", "PPO", "--env",
                  "Pendulum-v1", "--episodes", "2", "--random-episodes", "2", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    demos = load_demos(out)
    assert demos.n_episodes == 2 and len(demos.observations) == 400
    assert demos.metadata["source"]["kind"] == "sb3"
    # The recorded actions are the model's own deterministic actions on those states.
    expected, _ = model.predict(demos.observations, deterministic=True)
    np.testing.assert_allclose(demos.actions, np.clip(expected, -2, 2), rtol=1e-5, atol=1e-6)
    wrong = bcgail("demos", "collect", "--sb3", str(zip_path), "--algo", "SAC", "--env",
                   "Pendulum-v1", "--episodes", "1", "--out", str(tmp_path / "w.npz"))
    assert wrong.returncode == 2 and wrong.stderr.startswith("error: cannot load")
    assert len(wrong.stderr.strip().splitlines()) == 1
    missing_algo = bcgail("demos", "collect", "--sb3", str(zip_path), "--env", "Pendulum-v1",
                          "--episodes", "1", "--out", str(tmp_path / "m.npz"))
    assert missing_algo.returncode == 2 and "needs --algo" in missing_algo.stderr


def test_a_missing_optional_package_names_both_install_forms() -> None:
    with pytest.raises(UserError) as caught:
        _require("bcgail_no_such_module", "minari")
    assert str(caught.value) == (
        "this importer needs the `bcgail_no_such_module` package; install it with "
        "pip install 'bcgail[minari]' (in a checkout: pip install -e '.[minari]')")
