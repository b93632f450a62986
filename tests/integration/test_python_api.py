"""The Python API (bcgail.train, Run, load_policy, evaluate, Demonstrations), its
extension points (env factories, module:Id, env kwargs, nets, reward models), evaluation
during training and the device option."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from torch import nn

import bcgail
from tests.conftest import assert_clean_error, bcgail as cli

ROOT = Path(__file__).resolve().parents[2]
# CartPole PPO in two iterations of 1,024 steps: a second or two
TINY = dict(algo="ppo", steps=2048, n_envs=2, n_steps=512, epochs=1, minibatches=2,
            eval_episodes=2)
TIMINGS = {"steps_per_s", "time_collect", "time_reward", "time_update", "wall_time"}


def _learning_rows(run_dir: Path) -> list[dict[str, str]]:
    with open(run_dir / "metrics.csv", newline="") as f:
        return [{k: v for k, v in row.items() if k not in TIMINGS and not k.startswith("eval_")}
                for row in csv.DictReader(f)]


def _weights(run_dir: Path, name: str = "policy.pt") -> dict[str, torch.Tensor]:
    return torch.load(run_dir / name, weights_only=True)["policy"]


def test_public_names() -> None:
    for name in ("TrainConfig", "train", "Run", "Policy", "load_policy", "evaluate",
                 "Demonstrations", "RewardModel", "Pairs", "run_suite", "report", "UserError"):
        assert name in dir(bcgail) and getattr(bcgail, name) is not None
    with pytest.raises(AttributeError):
        bcgail.no_such_name  # noqa: B018
    assert issubclass(bcgail.UserError, ValueError)


def test_train_returns_run_and_policy_predicts_like_sb3(tmp_path: Path) -> None:
    seen: list[int] = []
    run = bcgail.train(env="CartPole-v1", out=tmp_path / "r", tensorboard=False,
                       callbacks=[lambda row: seen.append(int(row["iteration"]))], **TINY)
    assert run.directory == tmp_path / "r" and run.config.algo == "ppo"
    assert seen == [0, 1] and [r["iteration"] for r in run.metrics] == [0.0, 1.0]
    assert run.final["episodes"] == 2 and len(run.final["returns"]) == 2
    assert run.evaluations == [] and run.best_policy is None
    # both evaluation modes on the same seeds; the headline is the sampled one
    modes = run.final["modes"]
    assert modes["sampled"]["returns"] == run.final["returns"]
    assert len(modes["mean_action"]["returns"]) == 2
    policy = run.policy
    obs, _ = gym.make("CartPole-v1").reset(seed=0)
    action, state = policy.predict(obs, deterministic=True)
    assert state is None and np.ndim(action) == 0 and action in (0, 1)
    batch, _ = policy.predict(np.stack([obs] * 5), deterministic=True)
    assert batch.shape == (5,) and (batch == action).all()
    with pytest.raises(bcgail.UserError, match="fit neither"):
        policy.predict(np.zeros(3))
    result = bcgail.evaluate(policy, "CartPole-v1", episodes=2, seed=3)
    again = bcgail.evaluate(bcgail.load_policy(run.directory), lambda: gym.make("CartPole-v1"),
                            episodes=2, seed=3)
    assert result.returns == again.returns and len(result.lengths) == 2


def test_box_actions_are_clipped_to_the_bounds(tmp_path: Path, pendulum_demos_file: Path
                                               ) -> None:
    run = bcgail.train(env="Pendulum-v1", algo="bc", demos=pendulum_demos_file, n_demos=3,
                       bc_epochs=2, eval_episodes=1, out=tmp_path / "bc", tensorboard=False)
    agent = run.policy.agent
    agent.policy.log_std.data.fill_(3.0)  # wide samples: most fall past +-2
    policy = bcgail.Policy(agent)
    actions, _ = policy.predict(np.zeros((200, 3), np.float32))
    assert actions.shape == (200, 1) and actions.min() >= -2.0 and actions.max() <= 2.0
    assert (np.abs(actions) == 2.0).any()


def test_evaluation_during_training_leaves_learning_unchanged(tmp_path: Path) -> None:
    rows: list[dict] = []

    class Watch:
        def on_evaluation(self, row: dict) -> None:
            rows.append(row)

    plain = bcgail.train(env="CartPole-v1", out=tmp_path / "plain", tensorboard=False,
                         **{**TINY, "steps": 5120})
    evaluated = bcgail.train(env="CartPole-v1", out=tmp_path / "eval", callbacks=[Watch()],
                             eval_every=2, eval_episodes_during=3, **{**TINY, "steps": 5120})
    assert _learning_rows(plain.directory) == _learning_rows(evaluated.directory)
    a, b = _weights(plain.directory), _weights(evaluated.directory)
    assert all(torch.equal(a[k], b[k]) for k in a)
    # iterations 2 and 4, and the last (5)
    assert [r["iteration"] for r in rows] == [2, 4, 5]
    assert [int(r["iteration"]) + 1 for r in evaluated.evaluations] == [2, 4, 5]
    assert all(r["eval_return"] >= 8 for r in rows)  # CartPole lasts 8 steps at least
    best = json.loads((evaluated.directory / "best.json").read_text())
    assert best["eval_return"] == max(r["eval_return"] for r in rows)
    assert evaluated.best_policy is not None
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(evaluated.directory / "tensorboard"))
    events.Reload()
    curve = [e.value for e in events.Scalars("eval_return")]
    assert curve == pytest.approx([r["eval_return"] for r in rows])


def test_eval_curves_in_the_report(tmp_path: Path) -> None:
    suite = tmp_path / "s.toml"
    suite.write_text('name = "s"\ndescription = "d"\nseeds = [0]\n[defaults]\nsteps = 3072\n'
                     'n_envs = 2\nn_steps = 512\nepochs = 1\nminibatches = 2\n'
                     'eval_episodes = 2\neval_every = 2\neval_episodes_during = 2\n'
                     '[[tasks]]\nenv = "CartPole-v1"\n[[methods]]\nname = "ppo"\n'
                     'algo = "ppo"\n')
    states = bcgail.run_suite(suite, tmp_path / "out")
    assert [s.status for s in states] == ["done"]
    report = bcgail.report(tmp_path / "out")
    text = report.read_text()
    assert "## Evaluation during training" in text and "eval-CartPole-v1.png" in text
    assert (tmp_path / "out" / "eval-CartPole-v1.png").stat().st_size > 1000


def test_bad_arguments_raise_typed_errors(tmp_path: Path) -> None:
    with pytest.raises(TypeError, match="env id"):
        bcgail.train(env=42, out=tmp_path / "a")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="factory"):
        bcgail.train(env=gym.make("CartPole-v1"), out=tmp_path / "a")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="TrainConfig"):
        bcgail.train("Hopper-v5")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="demos is a file path"):
        bcgail.train(env="CartPole-v1", demos=3, out=tmp_path / "a")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="unknown settings"):
        bcgail.train(env="CartPole-v1", stepz=5, out=tmp_path / "a")
    with pytest.raises(TypeError, match="RewardModel"):
        bcgail.train(env="CartPole-v1", reward_model=object(), out=tmp_path / "a")
    with pytest.raises(TypeError, match="run directory"):
        bcgail.load_policy(3)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="Policy"):
        bcgail.evaluate(object(), "CartPole-v1")
    assert not (tmp_path / "a").exists()


def test_api_errors_carry_the_cli_messages(tmp_path: Path) -> None:
    with pytest.raises(bcgail.UserError) as caught:
        bcgail.train(env="NoSuchEnv-v0", out=tmp_path / "a")
    proc = cli("train", "--env", "NoSuchEnv-v0", "--out", str(tmp_path / "b"))
    assert_clean_error(proc, "unknown environment")
    assert proc.stderr.strip() == f"error: {caught.value}"
    with pytest.raises(bcgail.UserError, match="must be positive"):
        bcgail.train(env="CartPole-v1", algo="ppo", steps=0, out=tmp_path / "a")


def test_device_cuda_without_a_gpu_is_one_error_line(tmp_path: Path) -> None:
    if torch.cuda.is_available():
        pytest.skip("a GPU is present")
    proc = cli("train", "--algo", "ppo", "--env", "CartPole-v1", "--device", "cuda",
               "--out", str(tmp_path / "r"))
    assert_clean_error(proc, "--device cuda: torch sees no CUDA GPU")
    assert not (tmp_path / "r").exists()
    assert_clean_error(cli("train", "--env", "CartPole-v1", "--device", "tpu",
                           "--out", str(tmp_path / "r")), "--device must be")


@pytest.mark.parametrize("device", ["cpu", "auto"])
def test_the_device_path_on_the_cpu(tmp_path: Path, device: str) -> None:
    run = bcgail.train(env="CartPole-v1", device=device, out=tmp_path / device,
                       tensorboard=False, **TINY)
    base = bcgail.train(env="CartPole-v1", out=tmp_path / "base", tensorboard=False, **TINY) \
        if device == "cpu" else None
    if base is not None:
        assert _learning_rows(run.directory) == _learning_rows(base.directory)
    assert run.final["episodes"] == 2


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_bc_gail_on_cuda(tmp_path: Path, pendulum_demos_file: Path) -> None:
    run = bcgail.train(env="Pendulum-v1", algo="bc-gail", demos=pendulum_demos_file,
                       n_demos=3, steps=4096, n_envs=2, n_steps=1024, minibatches=4, epochs=2,
                       disc_warmup_iterations=1, disc_warmup_epochs=2, eval_episodes=1,
                       device="cuda", out=tmp_path / "cuda", tensorboard=False)
    assert np.isfinite(run.final["return_mean"])


def test_env_factory_and_demos_from_arrays(tmp_path: Path) -> None:
    import sys

    sys.path.insert(0, str(ROOT / "examples"))
    try:
        from point_reach import PointReach, expert_action
    finally:
        sys.path.pop(0)
    env = PointReach()
    obs_list, act_list = [], []
    for episode in range(4):
        obs, _ = env.reset(seed=episode)
        for _ in range(50):
            obs_list.append(obs)
            act_list.append(expert_action(obs))
            obs = env.step(act_list[-1])[0]
    arrays = {"observations": np.array(obs_list, np.float64), "actions": np.array(act_list),
              "episode_lengths": [50] * 4}
    run = bcgail.train(env=lambda: gym.wrappers.TimeLimit(PointReach(), 50), demos=arrays,
                       algo="bc", n_demos=4, bc_epochs=300, eval_episodes=5,
                       out=tmp_path / "pr", tensorboard=False)
    config = json.loads((run.directory / "config.json").read_text())
    assert config["env"].startswith("bcgail-user/") and config["n_envs"] == 8
    assert config["demos"] == str((run.directory / "demos.npz").resolve())
    saved = bcgail.Demonstrations.load(run.directory / "demos.npz")
    assert saved.observations.dtype == np.float32 and saved.n_episodes == 4
    # The random policy's return from these starts is about -40; BC of the expert far above.
    assert run.final["return_mean"] > -25


def test_a_vector_env_needs_same_step_autoreset(tmp_path: Path) -> None:
    envs = gym.vector.SyncVectorEnv([lambda: gym.make("CartPole-v1")] * 2)
    with pytest.raises(bcgail.UserError, match="SAME_STEP"):
        bcgail.train(env=envs, out=tmp_path / "a", **TINY)
    same = gym.vector.SyncVectorEnv([lambda: gym.make("CartPole-v1")] * 3,
                                    autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    run = bcgail.train(env=same, out=tmp_path / "b", tensorboard=False,
                       **{**TINY, "n_envs": 3})
    assert run.config.n_envs == 3 and run.final["env_steps"] == 3072
    same.close()


def test_env_module_id_and_env_kwargs_from_the_cli(tmp_path: Path) -> None:
    work = tmp_path / "work"
    work.mkdir()
    shutil.copy(ROOT / "examples" / "point_reach.py", work)
    small = ["--n-envs", "2", "--n-steps", "128", "--epochs", "1", "--minibatches", "2",
             "--eval-episodes", "2", "--quiet", "--no-tensorboard"]
    proc = cli("train", "--algo", "ppo", "--env", "point_reach:PointReach-v0", "--steps", "512",
               "--out", "r", *small, cwd=work)
    assert proc.returncode == 0, proc.stderr
    assert json.loads((work / "r" / "config.json").read_text())["env"] == \
        "point_reach:PointReach-v0"
    proc = cli("eval", "r", "--episodes", "2", "--json", cwd=work)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["lengths"] == [50, 50]
    assert_clean_error(cli("train", "--env", "no_such_module:X-v0", "--out", "q", cwd=work),
                       "cannot import module 'no_such_module'")
    # speed 0: the point never moves, so every step costs its distance from the start
    proc = cli("train", "--algo", "ppo", "--env", "point_reach:PointReach-v0", "--steps", "512",
               "--env-kwargs", "speed=0", "--out", "still", *small, cwd=work)
    assert proc.returncode == 0, proc.stderr
    config = json.loads((work / "still" / "config.json").read_text())
    assert config["env_kwargs"] == {"speed": 0}
    rows = list(csv.DictReader(open(work / "still" / "metrics.csv")))
    moving = list(csv.DictReader(open(work / "r" / "metrics.csv")))
    assert rows[-1]["episode_return"] != moving[-1]["episode_return"]
    assert_clean_error(cli("train", "--algo", "ppo", "--env", "CartPole-v1", "--env-kwargs",
                           "bogus=1", "--out", "b", cwd=work),
                       "with --env-kwargs {\"bogus\": 1}")
    assert not (work / "b").exists()


class ConstantReward:
    """A reward model of the protocol that pays 0.25 per step and counts its calls."""

    def __init__(self) -> None:
        self.updates = 0

    def update(self, policy, expert, iteration):  # type: ignore[no-untyped-def]
        assert expert is not None and len(expert) > 0
        self.updates += 1
        return {}

    def reward(self, policy, env_rewards):  # type: ignore[no-untyped-def]
        return np.full(len(policy), 0.25, np.float32)

    def state_dict(self) -> dict:
        return {"updates": self.updates}

    def load_state_dict(self, state: dict) -> None:
        self.updates = state["updates"]


def test_custom_reward_model(tmp_path: Path, pendulum_demos_file: Path) -> None:
    model = ConstantReward()
    run = bcgail.train(env="Pendulum-v1", algo="gail", demos=pendulum_demos_file, n_demos=3,
                       steps=2048, n_envs=2, n_steps=512, epochs=1, minibatches=2,
                       eval_episodes=1, reward_model=model, out=tmp_path / "r",
                       tensorboard=False)
    assert model.updates == 2
    assert [r["reward_mean"] for r in run.metrics] == [0.25, 0.25]
    assert all(r["disc_loss"] is None for r in run.metrics)  # no discriminator ran
    with pytest.raises(bcgail.UserError, match="takes no reward model"):
        bcgail.train(env="Pendulum-v1", algo="bc", demos=pendulum_demos_file,
                     reward_model=model, out=tmp_path / "bc")


def test_policy_settings_and_a_custom_net(tmp_path: Path) -> None:
    run = bcgail.train(env="CartPole-v1", policy_hidden=(32, 16), policy_activation="relu",
                       out=tmp_path / "w", tensorboard=False, **TINY)
    actor = run.policy.module.actor
    assert [m.out_features for m in actor if isinstance(m, nn.Linear)] == [32, 16, 2]
    assert any(isinstance(m, nn.ReLU) for m in actor)

    def net(in_dim: int, out_dim: int) -> nn.Module:
        return nn.Sequential(nn.Linear(in_dim, 24), nn.LayerNorm(24), nn.SiLU(),
                             nn.Linear(24, out_dim))

    own = bcgail.train(env="CartPole-v1", net=net, out=tmp_path / "own", tensorboard=False,
                       **TINY)
    with pytest.raises(bcgail.UserError, match="custom network"):
        bcgail.load_policy(own.directory)
    policy = bcgail.load_policy(own.directory, net=net)
    assert isinstance(policy.module.actor[1], nn.LayerNorm)
    assert bcgail.evaluate(policy, "CartPole-v1", episodes=1).lengths[0] >= 8
    assert_clean_error(cli("train", "--env", "KeyDoorRef-8x8-v0", "--policy-activation",
                           "relu", "--out", str(tmp_path / "k")), "ego-mlp")


def test_demos_path_is_stored_absolute(tmp_path: Path, cartpole_demos_file: Path) -> None:
    work = tmp_path / "work"
    work.mkdir()
    shutil.copy(cartpole_demos_file, work / "d.npz")
    proc = cli("train", "--algo", "bc", "--env", "CartPole-v1", "--demos", "d.npz",
               "--n-demos", "2", "--bc-epochs", "2", "--eval-episodes", "1", "--quiet",
               "--out", "r", cwd=work)
    assert proc.returncode == 0, proc.stderr
    config = json.loads((work / "r" / "config.json").read_text())
    assert config["demos"] == str((work / "d.npz").resolve())
    assert config["provenance"]["demos_as_given"] == "d.npz"
    # --config from another directory finds the demos
    proc = cli("train", "--config", str(work / "r"), "--out", str(tmp_path / "again"),
               "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr


def test_float64_demos_are_cast_with_a_note(tmp_path: Path, capsys: pytest.CaptureFixture
                                            ) -> None:
    demos = bcgail.Demonstrations.from_arrays(np.zeros((6, 3)), np.zeros((6, 1)), [2, 4],
                                              env_id="Pendulum-v1")
    assert demos.observations.dtype == np.float32 and demos.actions.dtype == np.float32
    assert capsys.readouterr().err.count("cast to float32") == 2
    with pytest.raises(bcgail.UserError, match="check the arrays"):
        bcgail.Demonstrations.from_arrays(np.zeros((6, 3)), np.zeros((5, 1)))
    path = tmp_path / "d.npz"
    demos.save(path)
    assert bcgail.Demonstrations.load(path).episode_lengths.tolist() == [2, 4]


def test_tiny_imitation_suite_is_shipped(tmp_path: Path) -> None:
    proc = cli("run", "tiny-imitation", "--list", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert [line.split()[0] for line in proc.stdout.splitlines()] == [
        "KeyDoorRef-8x8-v0/bc-gail/seed0", "KeyDoorRef-8x8-v0/gail/seed0",
        "KeyDoorRef-8x8-v0/bc/seed0"]


@pytest.mark.slow
@pytest.mark.parametrize("example", sorted(p.stem for p in (ROOT / "examples").glob("*.py")
                                           if p.stem != "point_reach"))
def test_examples_run(tmp_path: Path, example: str) -> None:
    import subprocess
    import sys

    for path in (ROOT / "examples").glob("*.py"):
        shutil.copy(path, tmp_path)
    proc = subprocess.run([sys.executable, f"{example}.py"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip(), "an example prints what it did"


def test_video_every_writes_short_gifs(tmp_path: Path) -> None:
    pytest.importorskip("pygame")  # CartPole draws its frames with pygame
    run = bcgail.train(env="CartPole-v1", video_every=2, out=tmp_path / "v", tensorboard=False,
                       **{**TINY, "steps": 4096})
    gifs = sorted(p.name for p in (run.directory / "videos").iterdir())
    assert gifs == ["iter000002.gif", "iter000004.gif"]
    import imageio.v3 as iio

    frames = iio.imread(run.directory / "videos" / "iter000002.gif")
    assert 8 <= len(frames) <= 200 and frames.shape[-1] == 3
