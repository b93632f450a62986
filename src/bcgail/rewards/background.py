"""A reward model trained in a second process, while this one updates the policy.

An iteration of the loop is collect -> critic update -> rewards -> policy update, each
waiting for the one before, so a run keeps one core busy. Where the rollout is scored
by the critic as it was *before* its update on that rollout (``disc_reward_timing =
"before"``, the order of OpenAI baselines' GAIL, whose rollouts are scored while they are
collected), the critic's update is needed only by the next iteration's rewards: it can
run on the second core during the policy update and the next collect. That is
``parallel_critic = true``: the same algorithm as ``disc_reward_timing = "before"`` in one
process, except that the critic draws its minibatches from a random stream of its own
(here the learner and the critic share one), so runs differ from the one-process runs
as two seeds do, not by construction.

The worker is forked with the model as it stands, so its weights start where the
one-process run's do; a checkpoint holds its weights, optimiser and random stream.
"""

from __future__ import annotations

import io
import multiprocessing as mp
import traceback
from multiprocessing.connection import Connection
from typing import Any

import numpy as np
import torch

from bcgail.rewards.base import Pairs, RewardModel

# The critic's own random stream is seeded from the run's seed plus this (a prime, so
# that the streams of nearby seeds do not meet).
SEED_OFFSET = 1_000_003


def _to_bytes(state: dict) -> bytes:
    # Tensors cross the pipe as bytes: sent as they are, torch would move them into
    # memory shared by both processes, so the worker's next update would change the
    # state the parent holds (a checkpoint being written, say) under its feet.
    buffer = io.BytesIO()
    torch.save(state, buffer)
    return buffer.getvalue()


def _from_bytes(data: bytes) -> dict:
    return torch.load(io.BytesIO(data), weights_only=True)


def _serve(conn: Connection, model: RewardModel, seed: int) -> None:
    # The worker: one request at a time, in order, so a run is reproducible.
    generator = getattr(model, "generator", None)
    if isinstance(generator, torch.Generator):
        generator.manual_seed(seed + SEED_OFFSET)
    expert: Pairs | None = None
    try:
        while True:
            cmd, *args = conn.recv()
            try:
                if cmd == "step":
                    policy, env_rewards, new_expert, iteration = args
                    if new_expert is not None:
                        expert = new_expert
                    conn.send(("ok", model.reward(policy, env_rewards)))
                    conn.send(("ok", model.update(policy, expert, iteration)))
                elif cmd == "state":
                    state = {"model": model.state_dict()}
                    if isinstance(generator, torch.Generator):
                        state["generator"] = generator.get_state()
                    conn.send(("ok", _to_bytes(state)))
                elif cmd == "load":
                    state = _from_bytes(args[0])
                    model.load_state_dict(state["model"])
                    if isinstance(generator, torch.Generator) and "generator" in state:
                        generator.set_state(state["generator"])
                    conn.send(("ok", None))
                elif cmd == "close":
                    return
            except Exception:  # noqa: BLE001 - handed to the parent, which raises it
                conn.send(("error", traceback.format_exc()))
    finally:
        conn.close()


class BackgroundRewardModel:
    """``model`` in a forked worker process: :meth:`reward_then_update` scores a rollout
    with the model as it stands and starts its update on that rollout, which
    :meth:`finish_update` waits for.

    Args:
        model: the reward model (its state when this is made is the worker's start).
        seed: the run's seed; the worker's model draws from ``seed + SEED_OFFSET``.
    """

    def __init__(self, model: RewardModel, seed: int) -> None:
        if torch.get_num_threads() != 1:
            # A forked child of a process whose torch ran a thread pool can hang in its
            # first parallel op (the OpenMP pool is not copied): refuse rather than hang.
            raise ValueError("a background reward model needs torch.set_num_threads(1) "
                             f"first (this process has {torch.get_num_threads()} threads)")
        self.needs_next_obs = bool(getattr(model, "needs_next_obs", False))
        # fork: the worker starts from this very model (weights, optimiser, expert
        # caches) without pickling it.
        ctx = mp.get_context("fork")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, args=(child, model, seed), daemon=True)
        self._proc.start()
        child.close()
        self._expert_sent: Pairs | None = None
        self._pending = False

    def _receive(self) -> Any:
        try:
            status, value = self._conn.recv()
        except EOFError as err:
            raise RuntimeError("the critic's worker process ended unexpectedly "
                               f"(exit code {self._proc.exitcode})") from err
        if status == "error":
            raise RuntimeError(f"the critic's worker process failed:\n{value}")
        return value

    def reward_then_update(self, policy: Pairs, env_rewards: np.ndarray,
                           expert: Pairs | None, iteration: int) -> np.ndarray:
        """The rewards of ``policy`` under the model as it stands; its update on
        ``policy`` and ``expert`` then runs in the worker until :meth:`finish_update`."""
        if self._pending:
            raise RuntimeError("finish_update() the last update before starting another")
        # The expert pairs cross once while they stay the same object (the loop hands
        # over the same one while the agent's filter is static).
        new_expert = None if expert is self._expert_sent else expert
        self._conn.send(("step", policy, env_rewards, new_expert, iteration))
        self._expert_sent = expert
        self._pending = True
        return self._receive()

    def finish_update(self) -> dict[str, float]:
        """Wait for the update :meth:`reward_then_update` started; return its metrics."""
        if not self._pending:
            raise RuntimeError("no update is running")
        self._pending = False
        return self._receive()

    def update(self, policy: Pairs, expert: Pairs | None, iteration: int) -> dict[str, float]:
        """Refused: this model scores before it updates (:meth:`reward_then_update`)."""
        raise RuntimeError("a background reward model updates through reward_then_update()")

    def reward(self, policy: Pairs, env_rewards: np.ndarray) -> np.ndarray:
        """Refused, as :meth:`update`."""
        raise RuntimeError("a background reward model scores through reward_then_update()")

    def state_dict(self) -> dict:
        """The worker's model state and random stream (between updates only)."""
        if self._pending:
            raise RuntimeError("finish_update() before saving the reward model")
        self._conn.send(("state",))
        return _from_bytes(self._receive())

    def load_state_dict(self, state: dict) -> None:
        """Restore a :meth:`state_dict` in the worker."""
        self._conn.send(("load", _to_bytes(state)))
        self._receive()

    def close(self) -> None:
        """Stop the worker (idempotent)."""
        if self._proc.is_alive():
            try:
                self._conn.send(("close",))
            except (BrokenPipeError, OSError):
                pass
            self._proc.join(timeout=5)
            if self._proc.is_alive():
                self._proc.kill()
        self._conn.close()
