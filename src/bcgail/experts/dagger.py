"""A CarRacing expert whose actions the frames explain: the pursuit driver distilled into
a CNN policy on the 4-frame stack by DAgger (Ross, Gordon and Bagnell, 2011).

The pursuit driver steers by the track's geometry, which the 96x96 frames show only in
part, so BC from its demonstrations has to guess. The student here is the agent's own
small-CNN policy. Each round drives 8 envs for 1,000 steps, each step executing the
driver's action with probability ``beta_decay ** round`` and the student's mean action
otherwise; the driver labels every state visited, and the student is refitted (the BC
loss, ``-log pi(a_driver | frames)``) on all the labelled states so far. From round 1 on
it learns to recover from its own mistakes, which demonstrations alone never show.

The result is an ordinary run directory (``policy.pt``, ``config.json``), so `bcgail demos
collect --expert DIR` records its demonstrations, with mean actions, like any expert's.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from bcgail.algos.bc import BCConfig, train_bc
from bcgail.envs.carracing.env import CarRacingVectorEnv, action_space, observation_space
from bcgail.envs.carracing.registry import ENV_ID
from bcgail.evaluation import evaluate
from bcgail.experts.dagger_settings import DaggerSettings
from bcgail.experts.pursuit import PursuitDriver
from bcgail.metrics import write_rows
from bcgail.nets.agent import Agent
from bcgail.utils.atomic import write_json_atomic


@dataclass
class RoundData:
    """One round's labelled states and what its episodes scored."""

    obs: np.ndarray  # (n_envs * steps, 4, 96, 96) uint8, env-major
    labels: np.ndarray  # (n_envs * steps, 3) the driver's actions
    returns: list[float]  # the episodes that ended within the round
    driver_fraction: float  # of the steps that executed the driver's action


def drive_round(envs: CarRacingVectorEnv, agent: Agent | None, beta: float, steps: int,
                seed: int, rng: np.random.Generator) -> RoundData:
    """``steps`` steps of every env from ``reset(seed=seed)``; with ``agent`` None the
    driver drives alone."""
    n = envs.num_envs
    obs, _ = envs.reset(seed=seed)
    drivers = [PursuitDriver() for _ in range(n)]
    policy = agent.policy.snapshot() if agent is not None else None
    low, high = action_space().low, action_space().high
    frames = np.empty((steps, n, *obs.shape[1:]), np.uint8)
    labels = np.empty((steps, n, 3), np.float32)
    totals, returns, by_driver = np.zeros(n), [], 0
    for t in range(steps):
        label = np.stack([d.action(sim) for d, sim in zip(drivers, envs.sims)])
        frames[t], labels[t] = obs, label
        action = label
        if policy is not None and beta < 1.0:
            mean, _ = policy.act(agent.normalize_flat(obs), rng, deterministic=True)
            use_driver = rng.random(n) < beta
            by_driver += int(use_driver.sum())
            action = np.where(use_driver[:, None], label, np.clip(mean, low, high))
        else:
            by_driver += n
        obs, reward, terminated, truncated, _ = envs.step(action.astype(np.float32))
        totals += reward
        for i in np.flatnonzero(terminated | truncated):
            returns.append(float(totals[i]))
            totals[i] = 0.0
            drivers[i] = PursuitDriver()  # a new track: start from its start line
    # Env-major, so that each env's steps lie together (the validation split takes envs).
    return RoundData(frames.swapaxes(0, 1).reshape(n * steps, *obs.shape[1:]),
                     labels.swapaxes(0, 1).reshape(n * steps, 3), returns,
                     by_driver / (n * steps))


def distil_pursuit(out: str | Path, settings: DaggerSettings | None = None,
                   on_round: Callable[[dict[str, Any]], None] | None = None) -> Agent:
    """Run DAgger into ``out`` (a new directory); returns the final student.

    Writes ``policy.pt`` after every round, ``dagger.csv`` (one row per round),
    ``config.json`` and, at the end, ``final.json`` with the student's mean-action return
    over ``eval_episodes`` tracks from ``eval_seed``.
    """
    s = settings or DaggerSettings()
    s.validate()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=False)
    write_json_atomic(out / "config.json", {"env": ENV_ID, "algo": "dagger-pursuit",
                                            "cnn": "small", "dagger": asdict(s)})
    torch.manual_seed(s.seed)
    generator = torch.Generator().manual_seed(s.seed)
    rng = np.random.default_rng(s.seed)
    agent = Agent.for_spaces(observation_space(), action_space(), cnn="small")
    envs = CarRacingVectorEnv(s.n_envs)
    per_round = s.n_envs * s.steps
    obs = np.empty((s.rounds * per_round, *observation_space().shape), np.uint8)
    labels = np.empty((s.rounds * per_round, 3), np.float32)
    history: list[dict[str, Any]] = []
    for k in range(s.rounds):
        t0 = time.perf_counter()
        beta = s.beta_decay ** k
        # Round k's tracks: its own seeds, far from the demos' (0-19) and evaluation's.
        data = drive_round(envs, agent if k > 0 else None, beta, s.steps,
                           1_000_000 + s.seed * 100_000 + k * s.n_envs, rng)
        obs[k * per_round:(k + 1) * per_round] = data.obs
        labels[k * per_round:(k + 1) * per_round] = data.labels
        t1 = time.perf_counter()
        rows = np.arange((k + 1) * per_round)
        # Env 0 of every round validates (its 1,000 steps lie together, env-major).
        val = (rows % per_round) < s.steps
        fit = train_bc(agent.policy, obs[:(k + 1) * per_round], labels[:(k + 1) * per_round],
                       rows[~val], rows[val],
                       BCConfig(epochs=s.epochs, batch_size=s.batch_size, lr=s.lr,
                                patience=s.epochs), generator)
        agent.save(out / "policy.pt")
        record = {"round": k, "beta": beta, "driver_fraction": data.driver_fraction,
                  "labelled_states": int((k + 1) * per_round),
                  "episodes": len(data.returns),
                  "episode_return": float(np.mean(data.returns)) if data.returns else None,
                  "train_loss": fit[-1]["train_loss"],
                  "val_loss": min(r["val_loss"] for r in fit),
                  "time_drive": t1 - t0, "time_fit": time.perf_counter() - t1}
        history.append(record)
        write_rows(out / "dagger.csv", history, list(record))
        if on_round is not None:
            on_round(record)
    envs.close()
    result = evaluate(agent, ENV_ID, s.eval_episodes, s.eval_seed, deterministic=True)
    write_json_atomic(out / "final.json", {
        "eval_return_mean": result.mean, "eval_return_std": result.std,
        "eval_returns": result.returns, "eval_episodes": s.eval_episodes,
        "eval_seed": s.eval_seed, "eval_deterministic": True})
    return agent
