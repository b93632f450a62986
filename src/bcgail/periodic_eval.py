"""Evaluation during training (``eval_every``) and short GIFs of the policy
(``video_every``), both off by default.

Every evaluation plays the same episodes: seeds ``EVAL_SEED``, ``EVAL_SEED + 1``, ...
and a NumPy generator of its own, so two evaluations differ only by the policy, and
training's random streams are never touched (a run with evaluations learns exactly what
it learns without them). The best evaluation's policy is kept as ``policy_best.pt``
beside the last one (``policy.pt``), with its iteration and return in ``best.json``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from bcgail.utils.atomic import write_json_atomic
from bcgail.nets.agent import Agent

# The first episode's seed of every evaluation during training: apart from the final
# evaluation's (10,000), so the two never share start states.
EVAL_SEED = 50_000
BEST_POLICY = "policy_best.pt"
BEST_RECORD = "best.json"
# frames of one training-time GIF at most: a short look, not a film
VIDEO_MAX_FRAMES = 200
EVAL_COLUMNS = ["eval_return", "eval_return_std", "eval_score"]


class PeriodicEvaluation:
    """Evaluates ``agent`` every ``every`` iterations and records GIFs every
    ``video_every``.

    ``anchors``: (expert, random) returns for ``eval_score`` (the expert-normalised
    score), or None. ``make_env`` builds the evaluation env once; ``render_env`` one that
    renders RGB frames, made only when the first GIF is due.
    """

    def __init__(self, out: Path, env_id: str, every: int, episodes: int,
                 deterministic: bool, video_every: int = 0,
                 anchors: tuple[float, float] | None = None) -> None:
        from bcgail.envs import make_env

        self.out, self.env_id, self.every, self.episodes = out, env_id, every, episodes
        self.deterministic, self.video_every, self.anchors = deterministic, video_every, anchors
        self.env = make_env(env_id) if every else None
        self._video_env: Any = None
        record = out / BEST_RECORD
        # A resumed run keeps the best it had found before the stop.
        self.best: dict[str, Any] | None = (json.loads(record.read_text())
                                            if record.is_file() else None)

    def due(self, iteration: int, last: bool) -> bool:
        """Whether the evaluation runs after ``iteration`` (counted from 1)."""
        return bool(self.every) and (iteration % self.every == 0 or last)

    def evaluate(self, agent: Agent, iteration: int, env_steps: int) -> dict[str, float]:
        """Play the evaluation episodes; keep the policy if it is the best so far; return
        the ``eval_*`` metrics."""
        from bcgail.evaluation import agent_actor, run_episodes
        from bcgail.utils.scores import normalized_score

        assert self.env is not None
        act = agent_actor(agent, self.env, np.random.default_rng(EVAL_SEED), self.deterministic)
        result, _ = run_episodes(self.env, act, self.episodes, EVAL_SEED)
        row = {"eval_return": result.mean, "eval_return_std": result.std}
        if self.anchors is not None:
            row["eval_score"] = normalized_score(result.mean, *self.anchors)
        if self.best is None or result.mean > self.best["eval_return"]:
            agent.save(self.out / BEST_POLICY)
            self.best = {"iteration": iteration, "env_steps": env_steps,
                         "eval_return": result.mean, "episodes": self.episodes}
            write_json_atomic(self.out / BEST_RECORD, self.best)
        return row

    def video_due(self, iteration: int) -> bool:
        """Whether a GIF is recorded after ``iteration`` (counted from 1)."""
        return bool(self.video_every) and iteration % self.video_every == 0

    def record_video(self, agent: Agent, iteration: int) -> Path:
        """One episode (at most :data:`VIDEO_MAX_FRAMES` frames) as
        ``videos/iter{iteration}.gif``; returns its path."""
        from bcgail.evaluation import agent_actor, run_episodes
        from bcgail.video import first_frame_or_error, render_env, write_video

        if self._video_env is None:
            self._video_env = render_env(self.env_id, 320, 240)
            first_frame_or_error(self._video_env)
        env = self._video_env
        frames: list[np.ndarray] = []
        fps = float(env.metadata.get("render_fps") or 30)
        # GIF players show at most about 25 frames/s: render only the frames kept.
        every, ticks = max(1, int(np.ceil(fps / 25))), [0]

        def on_frame() -> None:
            if len(frames) < VIDEO_MAX_FRAMES and ticks[0] % every == 0:
                frames.append(env.render())
            ticks[0] += 1

        act = agent_actor(agent, env, np.random.default_rng(EVAL_SEED), self.deterministic)
        run_episodes(env, act, 1, EVAL_SEED, on_frame=on_frame)
        path = self.out / "videos" / f"iter{iteration:06d}.gif"
        path.parent.mkdir(parents=True, exist_ok=True)
        write_video(path, frames, fps / every)
        return path

    def close(self) -> None:
        """Close the envs."""
        for env in (self.env, self._video_env):
            if env is not None:
                env.close()
