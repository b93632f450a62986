"""A training run from a :class:`TrainConfig`: validate everything, then build the method's
composition, run it, save the policy and evaluate it."""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from bcgail.algos.bc import BCConfig, split_train_val, train_bc
from bcgail.algos.compose import (bc_term_factory, make_reward_model, resolve_device,
                                  schedule_for)
from bcgail.algos.registry import Method, resolve
from bcgail.utils.atomic import can_create, write_atomic, write_json_atomic
from bcgail.checkpoint import (CHECKPOINT, check_resumable, load_resume_checkpoint,
                               save_checkpoint)
from bcgail.config import TrainConfig, parse_columns
from bcgail.data.demonstrations import Demonstrations, check_fits_env, load_demos, save_demos
from bcgail.envs import make_env, make_vec_env
from bcgail.envs.factory import env_with_kwargs
from bcgail.envs.keydoor.env import keydoor_size
from bcgail.errors import UserError
from bcgail.evaluation import EvalResult, evaluate, normalized_score
from bcgail.pipeline.extend import check_source, continue_into
from bcgail.learners.loop import LoopSettings, OnPolicyLoop
from bcgail.learners.base import LearnerConfig
from bcgail.learners.policy_gradient import make_policy_gradient
from bcgail.learners.ppo import make_ppo
from bcgail.utils.locks import LOCK_FILE, lock_dir, release_dir
from bcgail.metrics import BC_COLUMNS, COLUMNS, MetricsLogger, truncate_metrics
from bcgail.nets.agent import Agent
from bcgail.nets.policy import NetFactory, grid_shape, image_shape
from bcgail.periodic_eval import EVAL_COLUMNS, PeriodicEvaluation
from bcgail.rewards.background import BackgroundRewardModel
from bcgail.rewards.dropped import DroppedObservations
from bcgail.rewards.subsampled import SubsampledExpert, subsample_rows
from bcgail.overrides import PROVENANCE_KEY, provenance
from bcgail.shipped import missing_demos_message, shipped_demos


@dataclasses.dataclass
class Prepared:
    """A validated run, ready to start: nothing has been written yet."""

    config: TrainConfig
    method: Method
    out: Path
    demos: Demonstrations | None
    resume: bool = False
    # A finished shorter run to go on from (``--continue-from``); None when resuming.
    continue_from: Path | None = None
    # The id the envs are made from: ``config.env``, or its registration with
    # ``config.env_kwargs`` (bcgail.envs.factory.env_with_kwargs).
    env_id: str = ""
    # Given through the Python API (bcgail.train) instead of being built from the config:
    # the training envs, the reward model, the policy's and value's network factory, and
    # in-memory demos, written to the run as demos.npz when it starts.
    vec_env: Any = None
    reward_model: Any = None
    net: NetFactory | None = None
    demos_to_write: Demonstrations | None = None
    # the demos path as the user gave it (config.demos holds it absolute)
    demos_as_given: str | None = None


def check_out_dir(out: Path, config: TrainConfig) -> bool:
    """Whether ``out`` holds an unfinished run of this very config (to resume).

    Refuses a finished run, a run of another config, any other non-empty directory, and a
    path that cannot be created.
    """
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out} is a file; pass a directory path")
    # The lock file alone is no content: a run killed before writing its config left it.
    if out.is_dir() and any(p.name != LOCK_FILE for p in out.iterdir()):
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
        # Where the run came from (version, commit) is not part of its config: a run
        # resumes under a newer commit too.
        saved.pop(PROVENANCE_KEY, None)
        # A setting added to bcgail after the run started is absent from its config.json;
        # at its default it is what the run ran with, so the run still resumes.
        differ = config.differences(saved)
        if differ:
            raise UserError(f"--out {out} holds an unfinished run with a different config "
                            f"({', '.join(differ)}); repeat its flags to resume it, or pass a "
                            "new directory")
        return True
    if not can_create(out):
        raise UserError(f"cannot create {out} (no write permission or a file in the way); "
                        "pass an --out under a writable directory")
    return False


def prepare(config: TrainConfig, out: str | Path,
            continue_from: str | Path | None = None, *, demos: Demonstrations | None = None,
            vec_env: Any = None, reward_model: Any = None,
            net: NetFactory | None = None) -> Prepared:
    """Validate the config, the env, the demos and ``out``; resolve defaults.

    The keyword arguments come from the Python API (:func:`bcgail.train`): ``demos`` in
    memory instead of ``config.demos``, a vector env to train in (``config.env`` still
    names the single env of evaluations), a reward model in place of the method's, and
    a factory of the policy's and value's networks.

    Raises :class:`UserError` for anything wrong; writes nothing. A valid run then takes
    the exclusive lock on ``out`` (creating it and its ``.lock`` file), held until
    :func:`run` finishes or the process ends, so a second writer of the same run is refused.
    ``continue_from``: a finished shorter run of the same config that a new ``out`` starts
    from (see :mod:`bcgail.pipeline.extend`); ignored when ``out`` already holds this run (a rerun
    of the same command resumes it).
    """
    config, method = resolve(config)
    env_id = env_with_kwargs(config.env, config.env_kwargs)
    check_device(config.device)
    if resolve_device(config.device).type != "cpu" and "ego-mlp" in (
            config.encoder, config.disc_encoder or config.encoder):
        raise UserError(f"--device {config.device}: the Key-Door lookup nets (ego-mlp) run on "
                        "the CPU only; use --device cpu or --encoder ego")
    if reward_model is not None and method.supervised:
        raise UserError(f"--algo {config.algo} learns by supervised BC and takes no reward "
                        "model; pick gail, bc-gail, bc-pretrain-gail or ppo")
    if reward_model is not None and config.parallel_critic:
        raise UserError("parallel_critic runs the method's own critic; drop it with a custom "
                        "reward model")
    if net is not None and (config.encoder != "mlp" or config.shared_trunk
                            or config.cnn is not None):
        raise UserError("a custom net reads flat observations with separate policy and value "
                        "nets; use --encoder mlp without --shared-trunk or --cnn")
    env = make_env(env_id)
    check_image_settings(config, method, env.observation_space)
    if config.encoder == "conv" and grid_shape(env.observation_space) is None:
        raise UserError(f"--encoder conv needs a 2-D grid of object ids, not observations "
                        f"{env.observation_space}; use --encoder mlp")
    for flag, value in (("--encoder ", config.encoder),
                        ("--set disc_encoder=", config.disc_encoder)):
        if value in ("ego", "ego-mlp") and keydoor_size(config.env) is None:
            raise UserError(f"{flag}{value} centres the view on the Key-Door agent; "
                            f"{config.env} is not a Key-Door env (use conv or mlp)")
    disc_encoder = config.disc_encoder or config.encoder
    uses_critic = method.reward in ("gail", "sail")
    if disc_encoder == "ego-mlp" and uses_critic and (
            config.critic not in ("bce", "logd") or config.disc_action_input != "head"):
        raise UserError("the ego-mlp critic takes --critic bce or logd with --set "
                        "disc_action_input=head; for --critic "
                        f"{config.critic} with disc_action_input="
                        f"{config.disc_action_input}, add --set disc_encoder=ego")
    if config.parallel_critic and not uses_critic:
        raise UserError(f"--set parallel_critic=true trains a critic; --algo {config.algo} "
                        "has none (use gail, bc-gail, bc-pretrain-gail or sail)")
    if config.parallel_critic and config.threads > 1:
        raise UserError("--set parallel_critic=true forks its critic process from a run "
                        "of one torch thread; drop --threads")
    if config.disc_encoder == "conv" and grid_shape(env.observation_space) is None:
        raise UserError(f"--set disc_encoder=conv needs a 2-D grid of object ids, not "
                        f"observations {env.observation_space}; use disc_encoder=mlp")
    if config.disc_action_input == "head" and not isinstance(env.action_space,
                                                             gym.spaces.Discrete):
        raise UserError(f"--set disc_action_input=head needs discrete actions, not "
                        f"{env.action_space}; use disc_action_input=concat")
    if config.disc_action_input == "none" and image_shape(env.observation_space) is not None:
        raise UserError("--set disc_action_input=none has no image critic; use "
                        "disc_action_input=concat on image observations")
    out = Path(out)
    given, as_given = demos, config.demos
    demos = None
    if method.needs_demos:
        if given is not None:
            demos = given
            # Written into the run when it starts, so that it resumes, evaluates and
            # reruns (--config) from its own directory.
            config.demos = str((out / "demos.npz").resolve())
        else:
            if config.demos is None:
                shipped = shipped_demos(config.env)
                if shipped is None:
                    raise UserError(missing_demos_message(config.env))
                config.demos = str(shipped)
            demos = load_demos(config.demos)
            config.demos = str(Path(config.demos).resolve())
        check_fits_env(demos, config.env, env.observation_space, env.action_space)
        demos = demos.first(config.n_demos)
    elif given is not None:
        raise UserError(f"--algo {config.algo} learns from the env reward and takes no "
                        "demonstrations; drop them or pick an imitation method")
    env.close()
    # Refuse a wrong --out or source before the lock creates anything.
    source = None
    if not check_out_dir(out, config) and continue_from is not None:
        source = Path(continue_from)
        check_source(source, config)
    lock_dir(out)
    try:
        # Again under the lock: another writer may have started or finished meanwhile.
        resume = check_out_dir(out, config)
        if resume:
            check_resumable(out)  # two damaged checkpoints: refused before anything starts
    except BaseException:
        release_dir(out)
        raise
    return Prepared(config, method, out, demos, resume, None if resume else source,
                    env_id=env_id, vec_env=vec_env, reward_model=reward_model, net=net,
                    demos_to_write=given if given is not None and method.needs_demos else None,
                    demos_as_given=as_given)


def check_device(device: str) -> None:
    """Refuse a CUDA device that torch cannot use here (no GPU, or no such index)."""
    if not device.startswith("cuda"):
        return
    if not torch.cuda.is_available():
        raise UserError(f"--device {device}: torch sees no CUDA GPU here (torch "
                        f"{torch.__version__}); use --device cpu, or install a CUDA build of "
                        "torch (docs/python-api.md, 'GPUs')")
    index = int(device.partition(":")[2] or 0)
    if index >= torch.cuda.device_count():
        raise UserError(f"--device {device}: there are {torch.cuda.device_count()} CUDA "
                        f"devices (0 to {torch.cuda.device_count() - 1})")


def check_image_settings(config: TrainConfig, method: Method, observation_space: Any) -> None:
    """Refuse settings that do not fit the observations: ``--cnn`` off images, and on
    images no CNN size or a net that cannot read pixels (the grid encoder, RED, SAIL and
    the Wasserstein critic have no image path)."""
    image = image_shape(observation_space)
    if image is None:
        if config.cnn is not None:
            raise UserError(f"--cnn applies to uint8 image observations only, not "
                            f"{observation_space}; drop --cnn")
        for name, off in (("disc_hide_rows", None), ("disc_augment", "none"),
                          ("disc_spectral_norm", False)):
            if getattr(config, name) != off:
                raise UserError(f"--set {name} applies to the image discriminator only, not "
                                f"observations {observation_space}; drop it")
        return
    if config.disc_hide_rows is not None and config.disc_hide_rows > image[1]:
        raise UserError(f"--set disc_hide_rows={config.disc_hide_rows}: the frames have "
                        f"{image[1]} rows; pick a row from 0 to {image[1]} or none")
    if config.cnn is None:
        raise UserError(f"image observations {observation_space} need a CNN: pass --cnn "
                        "small or --cnn authors")
    if config.encoder != "mlp":
        raise UserError(f"--encoder {config.encoder} is for grids of object ids; image "
                        "observations are read by the CNN (--cnn)")
    if method.reward in ("red", "sail"):
        raise UserError(f"--algo {method.name} has no image network; use gail, bc-gail or "
                        "bc-pretrain-gail on image observations")
    if method.reward == "gail" and config.critic != "bce":
        raise UserError(f"--critic {config.critic} has no image network; use --critic bce "
                        "on image observations")


def run(prep: Prepared, on_iteration: Callable[[dict[str, Any]], None] | None = None,
        tensorboard: bool = True, on_eval: Callable[[int, float], None] | None = None,
        on_bc_epoch: Callable[[dict[str, Any]], None] | None = None,
        on_evaluation: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Train, save ``policy.pt``, evaluate, write ``final.json``; return the final record.

    ``on_iteration(row)`` sees each iteration's (or BC epoch's) metrics, ``on_eval(k,
    return)`` each episode of the final evaluation, ``on_bc_epoch(row)`` each epoch of a
    BC pretraining phase (bc-pretrain-gail; a row like supervised BC's, see
    :func:`_pretrain_row`), which writes no metrics rows of its own, and
    ``on_evaluation(row)`` each evaluation during training (``eval_every``): its
    iteration, env steps and ``eval_*`` metrics.
    """
    cfg, method, out, demos = prep.config, prep.method, prep.out, prep.demos
    # One thread by default: the MuJoCo nets are tiny, and several threads contend (and
    # spin-wait) on a small, shared machine. Results are reproducible for a fixed count.
    torch.set_num_threads(cfg.threads)
    out.mkdir(parents=True, exist_ok=True)
    if prep.continue_from is not None and continue_into(prep.continue_from, out, cfg):
        # A supervised run, copied whole: the longer budget does not change it.
        release_dir(out)
        return json.loads((out / "final.json").read_text())
    if not prep.resume and prep.continue_from is None:
        if prep.demos_to_write is not None:
            save_demos(prep.demos_to_write, out / "demos.npz")
        record = provenance()
        if prep.demos_as_given is not None and prep.demos_as_given != cfg.demos:
            record["demos_as_given"] = prep.demos_as_given
        write_json_atomic(out / "config.json", {**cfg.to_dict(), PROVENANCE_KEY: record})
    checkpoint, note = load_resume_checkpoint(out)
    if note is not None:
        # A damaged latest checkpoint: the run goes on from the spare; say so once.
        print(f"warning: {note}", file=sys.stderr, flush=True)
    # Rows logged after the checkpoint resumed from are run again: drop them so none is
    # doubled (from the spare checkpoint that is one row more than from the latest).
    truncate_metrics(out / "metrics.csv", int(checkpoint["iteration"]) if checkpoint else 0)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    generator = torch.Generator().manual_seed(cfg.seed)
    start = time.perf_counter()
    columns = BC_COLUMNS if method.supervised else COLUMNS
    if cfg.eval_every:
        columns = columns + EVAL_COLUMNS
    logger = MetricsLogger(out, tensorboard=tensorboard, columns=columns)
    try:
        if method.supervised:
            agent, env_steps = _run_bc(prep, generator, logger, on_iteration), 0
            loop_time = 0.0  # (pure BC takes no environment steps while it learns)
        else:
            agent, env_steps, loop_time = _run_loop(prep, rng, generator, logger, on_iteration,
                                                    checkpoint, on_bc_epoch, on_evaluation)
    finally:
        logger.close()
    agent.save(out / "policy.pt")
    train_time = time.perf_counter() - start
    result = evaluate(agent, prep.env_id, cfg.eval_episodes,
                      deterministic=cfg.eval_deterministic, on_episode=on_eval)
    final = final_record(result, demos, cfg.eval_deterministic)
    # Both evaluation modes, on the same seeds: the paper scores sampled actions, and a
    # mean-action score is what many libraries report. The top level is the headline
    # (eval_deterministic's mode); "modes" holds both.
    other = evaluate(agent, prep.env_id, cfg.eval_episodes,
                     deterministic=not cfg.eval_deterministic)
    records = {cfg.eval_deterministic: {k: v for k, v in final.items() if k != "deterministic"},
               not cfg.eval_deterministic: {
                   k: v for k, v in final_record(other, demos, not cfg.eval_deterministic).items()
                   if k != "deterministic"}}
    final["modes"] = {"sampled": records[False], "mean_action": records[True]}
    final.update(env_steps=env_steps, train_time_s=train_time,
                 # The loop's time over every attempt: a resumed (or continued) run's
                 # steps/s counts all its steps against all the time they took.
                 loop_time_s=loop_time if env_steps else None,
                 steps_per_s=env_steps / loop_time if env_steps and loop_time else None)
    write_json_atomic(out / "final.json", final)
    release_dir(out)  # finished: any later writer is refused by final.json instead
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
        gauss = meta.get("random_gaussian_return")
        if gauss:
            # The paper's Table 1 normalises against its untrained-policy Random row.
            record.update(random_gaussian_return=gauss["mean"],
                          normalized_score_gaussian=normalized_score(
                              result.mean, expert["mean"], gauss["mean"]))
        sampled = meta.get("expert_return_sampled")
        if sampled:
            # Demos recorded with mean actions: the expert scored as the imitators are.
            record.update(expert_return_sampled=sampled["mean"],
                          normalized_score_sampled_expert=normalized_score(
                              result.mean, sampled["mean"], random["mean"]))
            if gauss:
                record["normalized_score_gaussian_sampled_expert"] = normalized_score(
                    result.mean, sampled["mean"], gauss["mean"])
    return record


def _spaces(env_id: str) -> tuple[Any, Any]:
    env = make_env(env_id)
    spaces = env.observation_space, env.action_space
    env.close()
    return spaces


def _new_agent(prep: Prepared, observation_space: Any, action_space: Any) -> Agent:
    cfg = prep.config
    agent = Agent.for_spaces(observation_space, action_space, shared=cfg.shared_trunk,
                             encoder=cfg.encoder,
                             cnn=cfg.cnn or "small",  # (prepare refused images without one)
                             hidden=cfg.policy_hidden, activation=cfg.policy_activation,
                             net=prep.net)
    agent.policy.to(resolve_device(cfg.device))
    return agent


def _anchors(demos: Demonstrations | None) -> tuple[float, float] | None:
    meta = demos.metadata if demos is not None else {}
    expert, random = meta.get("expert_return"), meta.get("random_return")
    return (expert["mean"], random["mean"]) if expert and random else None


def _run_loop(prep: Prepared, rng: np.random.Generator, generator: torch.Generator,
              logger: MetricsLogger, on_iteration: Callable[[dict[str, Any]], None] | None,
              checkpoint: dict[str, Any] | None,
              on_bc_epoch: Callable[[dict[str, Any]], None] | None = None,
              on_evaluation: Callable[[dict[str, Any]], None] | None = None
              ) -> tuple[Agent, int, float]:
    cfg, method, demos, out = prep.config, prep.method, prep.demos, prep.out
    envs = (prep.vec_env if prep.vec_env is not None
            else make_vec_env(prep.env_id, cfg.n_envs, cfg.seed, cfg.env_workers))
    agent = _new_agent(prep, envs.single_observation_space, envs.single_action_space)
    if method.pretrain_bc and checkpoint is None:
        assert demos is not None
        # A resumed run has these weights already. The epochs are only shown: they are in
        # bc_history.csv, and metrics.csv keeps one row per loop iteration.
        _fit_bc(cfg, agent, demos, generator, out,
                None if on_bc_epoch is None else lambda rec: on_bc_epoch(_pretrain_row(rec)))
    learner_config = LearnerConfig(lr=cfg.lr, epochs=cfg.epochs, minibatches=cfg.minibatches,
                                   value_coef=cfg.value_coef, entropy_coef=cfg.entropy_coef,
                                   max_grad_norm=cfg.max_grad_norm, adam_eps=cfg.adam_eps,
                                   optimizer=cfg.optimizer, lr_schedule=cfg.lr_schedule,
                                   normalize_advantages=cfg.normalize_advantages)
    assert cfg.learner is not None  # resolve() names the learner of every loop method
    if cfg.learner == "ppo":
        learner = make_ppo(agent.policy, learner_config, generator, cfg.clip)
    else:
        learner = make_policy_gradient(cfg.learner, agent.policy, learner_config, generator)
    reward_model = prep.reward_model if prep.reward_model is not None else make_reward_model(
        cfg, method, envs.single_observation_space, envs.single_action_space, generator)
    periodic = PeriodicEvaluation(out, prep.env_id, cfg.eval_every, cfg.eval_episodes_during,
                                  cfg.eval_deterministic, cfg.video_every, _anchors(demos))
    if cfg.disc_obs_drop:
        reward_model = DroppedObservations(reward_model, parse_columns(
            cfg.disc_obs_drop, int(np.prod(envs.single_observation_space.shape))))
    if cfg.disc_demo_subsample > 1 and demos is not None:
        # Its own stream, from the seed alone: a resumed run keeps the same pairs.
        rows = subsample_rows(demos.episode_lengths, cfg.disc_demo_subsample,
                              np.random.default_rng([cfg.seed, 20]))
        reward_model = SubsampledExpert(reward_model, rows)
    with contextlib.ExitStack() as stack:
        stack.callback(periodic.close)
        if cfg.parallel_critic:
            reward_model = BackgroundRewardModel(reward_model, cfg.seed)
            stack.callback(reward_model.close)  # also when the run fails or is stopped
        expert = (demos.observations, demos.actions) if demos is not None else None
        settings = LoopSettings(iterations=cfg.iterations, lr_iterations=cfg.lr_iterations,
                                n_steps=cfg.n_steps, gamma=cfg.gamma, gae_lambda=cfg.gae_lambda,
                                normalize_reward=cfg.normalize_reward,
                                freeze_obs_norm_at=cfg.freeze_obs_norm_at,
                                reward_actions=cfg.disc_actions,
                                reward_before_update=cfg.disc_reward_timing == "before",
                                truncation=cfg.truncation)
        loop = OnPolicyLoop(envs, agent, learner, reward_model, schedule_for(cfg, method), expert,
                            settings, rng, generator, cfg.seed,
                            extra_loss=bc_term_factory(cfg.bc_batch, generator)
                            if method.bc_term else None)
        if checkpoint is not None:
            loop.load_state_dict(checkpoint)

        saved_at = time.monotonic()

        def log(row: dict[str, Any]) -> None:
            nonlocal saved_at
            done, last = loop.iteration, loop.iteration >= loop.settings.iterations
            if periodic.due(done, last):
                # Into this iteration's row, before it is written: metrics.csv and
                # TensorBoard carry the evaluation curve at the steps it was taken.
                row.update(periodic.evaluate(agent, done, loop.env_steps))
                if on_evaluation is not None:
                    on_evaluation({"iteration": done, "env_steps": loop.env_steps,
                                   **{k: row[k] for k in EVAL_COLUMNS if k in row}})
            if periodic.video_due(done):
                periodic.record_video(agent, done)
            # Row first, then checkpoint: a kill in between re-runs (and re-logs) the
            # iterations since the last checkpoint (resuming drops their rows first).
            logger.log(row)
            now = time.monotonic()
            if now - saved_at >= cfg.checkpoint_interval_s or last:
                save_checkpoint(out / CHECKPOINT, loop.state_dict())
                saved_at = now
            if on_iteration is not None:
                on_iteration(row)

        loop.run(log)
    if prep.vec_env is None:
        envs.close()  # (the caller's own envs stay theirs to close)
    return agent, loop.env_steps, loop.wall_time


def _pretrain_row(rec: dict[str, float]) -> dict[str, Any]:
    """A pretraining epoch of :func:`_fit_bc` under the names supervised BC's progress rows
    use (``iteration`` = epoch, ``bc_loss`` = train loss), so one display shows both."""
    return {"iteration": rec["epoch"], "bc_loss": rec["train_loss"],
            "val_loss": rec["val_loss"], "best_val_loss": rec["best_val_loss"],
            "best_epoch": rec["best_epoch"], "rises": rec["rises"]}


def _fit_bc(cfg: TrainConfig, agent: Agent, demos: Demonstrations, generator: torch.Generator,
            out: Path, on_epoch: Callable[[dict[str, float]], None] | None = None) -> None:
    """Supervised BC of ``agent`` on ``demos``; writes ``bc_history.csv``.

    BC never sees its own states, so the filter is fitted to the training demos and then
    frozen: the policy acts with exactly the transform it was trained on (and, for
    bc-pretrain-gail, keeps it for the GAIL phase). With ``pretrain_obs="raw"`` (the
    authors' bc-pretrain-gail) BC trains on raw states and the filter is left untouched,
    so the GAIL phase starts a fresh running filter under the pretrained weights.
    """
    train_rows, val_rows = split_train_val(demos.n_episodes, demos.episode_lengths,
                                           cfg.bc_val_fraction)
    if cfg.pretrain_obs == "raw":
        obs = demos.observations.reshape(len(demos.observations), -1).astype(np.float32)
    else:
        agent.normalizer.update(demos.observations[train_rows])
        agent.normalizer.frozen = True
        obs = agent.normalize_flat(demos.observations)
    history: list[dict[str, float]] = []

    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=["epoch", "train_loss", "val_loss"])
            writer.writeheader()
            writer.writerows(history)

    best = {"val": float("inf"), "epoch": -1.0, "rises": 0.0}

    def record(rec: dict[str, float]) -> None:
        # What train_bc decides on, mirrored for the progress line: the best validation
        # loss (whose weights are kept) and the consecutive rises that stop it.
        prev = history[-1]["val_loss"] if history else None
        history.append(rec)
        if rec["val_loss"] < best["val"]:
            best["val"], best["epoch"] = rec["val_loss"], rec["epoch"]
        best["rises"] = best["rises"] + 1 if prev is not None and rec["val_loss"] > prev else 0
        # Rewritten every epoch (it is small), so a long BC shows its curve as it goes.
        write_atomic(out / "bc_history.csv", write)
        if on_epoch is not None:
            on_epoch({**rec, "best_val_loss": best["val"], "best_epoch": best["epoch"],
                      "rises": best["rises"]})

    train_bc(agent.policy, obs, demos.actions, train_rows, val_rows,
             BCConfig(epochs=cfg.bc_epochs, batch_size=cfg.bc_batch, lr=cfg.bc_lr,
                      max_grad_norm=cfg.max_grad_norm, patience=cfg.bc_patience),
             generator, record)


def _run_bc(prep: Prepared, generator: torch.Generator, logger: MetricsLogger,
            on_iteration: Callable[[dict[str, Any]], None] | None) -> Agent:
    cfg, demos, out = prep.config, prep.demos, prep.out
    assert demos is not None
    agent = _new_agent(prep, *_spaces(prep.env_id))

    start = time.perf_counter()

    def on_epoch(rec: dict[str, float]) -> None:
        row = {"iteration": rec["epoch"], "env_steps": 0, "bc_loss": rec["train_loss"],
               "val_loss": rec["val_loss"], "best_val_loss": rec["best_val_loss"],
               "alpha": 1.0, "wall_time": time.perf_counter() - start}
        # TensorBoard by epoch: every BC row has env_steps 0.
        logger.log(row, step=int(rec["epoch"]))
        if on_iteration is not None:
            on_iteration({**row, "best_epoch": rec["best_epoch"], "rises": rec["rises"]})

    _fit_bc(cfg, agent, demos, generator, out, on_epoch)
    return agent
