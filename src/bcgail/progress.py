"""What a training command shows while it runs: the start line, per-iteration progress
(a tqdm bar on a terminal, one plain line per ``log_every`` iterations otherwise), an ETA
that knows about the discriminator warm-up, supervised BC (and bc-pretrain-gail's BC
phase) by epoch, and the final
evaluation by episode. Everything goes to ``stream`` (stderr): stdout keeps the results.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TextIO


def _clock(seconds: float) -> str:
    """``1:02:03`` / ``2:03``."""
    seconds = max(0, int(round(seconds)))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


def _steps(n: int) -> str:
    """``1,015,808``."""
    return f"{n:,}"


def start_line(config: Any, method: Any, out: Any, *, resuming: bool,
               env_given: bool, steps_given: bool, demos_total: int | None,
               threads: int) -> str:
    """One line saying what is about to run; every default that chose something is named.

    ``config`` is the prepared :class:`TrainConfig`, ``method`` its method. ``demos_total``
    is the number of trajectories in the demos file (None without demos).
    """
    parts = [f"{config.algo} on {config.env}" + ("" if env_given else " (--env not given)")]
    if config.demos is not None:
        used = min(config.n_demos, demos_total) if demos_total else config.n_demos
        of = f" of {demos_total}" if demos_total is not None else ""
        parts.append(f"demos {config.demos} ({used}{of} trajectories)")
    if method.supervised:
        parts.append(f"supervised, up to {config.bc_epochs} epochs (no env steps)")
    else:
        total = config.iterations * config.batch_size
        text = (f"{_steps(total)} steps = {config.iterations} iterations x "
                f"{_steps(config.batch_size)} ({config.n_envs} "
                f"env{'s' if config.n_envs != 1 else ''} x "
                f"{config.n_steps} steps)")
        notes = []
        if not steps_given:
            notes.append("--steps not given: the default budget for this env")
        if total != config.steps:
            notes.append(f"{_steps(config.steps)} rounded up to whole iterations")
        horizon = getattr(config, "lr_horizon", None)
        if horizon is not None and horizon != config.steps:
            # Say it: this run is the prefix of a longer one, its lr never reaches 0.
            notes.append(f"lr decays over {_steps(horizon)} steps (--lr-horizon)")
        parts.append(text + (f" [{'; '.join(notes)}]" if notes else ""))
    parts.append(f"seed {config.seed}")
    parts.append(f"out {out}" + (" (resuming its last checkpoint)" if resuming else ""))
    workers = getattr(config, "env_workers", 0)
    parts.append(f"{threads} torch thread{'s' if threads != 1 else ''}"
                 + (f" + {workers} env worker process{'es' if workers != 1 else ''}"
                    if workers else ""))
    return "start: " + " | ".join(parts)


@dataclass
class Warmup:
    """Iterations ``< iterations`` train the discriminator ``ratio`` times longer than the
    ones after (``warmup_epochs / epochs``); ratio 1 means no warm-up."""

    iterations: int = 0
    ratio: float = 1.0


def warmup_for(config: Any, method: Any) -> Warmup:
    """The warm-up of this run's reward model (none for env / RED rewards or a frozen
    discriminator)."""
    if method.reward not in ("gail", "sail") or getattr(config, "frozen_discriminator", False):
        return Warmup()
    if config.disc_warmup_iterations <= 0 or config.disc_epochs <= 0:
        return Warmup()
    return Warmup(config.disc_warmup_iterations,
                  config.disc_warmup_epochs / config.disc_epochs)


class IterationEta:
    """Remaining seconds of a run from its measured iterations and the warm-up schedule.

    Warm-up iterations spend most of their time training the discriminator, so a rate
    measured on them overstates the rest by several times. The later iterations are
    predicted from the warm-up ones with their reward time divided by the warm-up ratio,
    until real later iterations replace the prediction.
    """

    def __init__(self, iterations: int, warmup: Warmup, start_iteration: int = 0) -> None:
        self.iterations, self.warmup = iterations, warmup
        self.next = start_iteration
        self.warm: list[float] = []  # seconds per warm-up iteration
        self.later_predicted: list[float] = []  # post-warm-up seconds predicted from them
        self.later: list[float] = []  # seconds per measured post-warm-up iteration

    def add(self, row: dict[str, Any]) -> None:
        """Take one iteration's metrics row (its timing columns)."""
        j = int(row.get("iteration", self.next))
        collect = float(row.get("time_collect") or 0.0)
        reward = float(row.get("time_reward") or 0.0)
        update = float(row.get("time_update") or 0.0)
        seconds = collect + reward + update
        if j < self.warmup.iterations:
            self.warm.append(seconds)
            self.later_predicted.append(collect + update + reward / self.warmup.ratio)
        elif j == 0:
            # The first iteration also pays for start-up (and RED fits its predictor then):
            # a stand-in until a second one is measured.
            self.later_predicted.append(seconds)
        else:
            self.later.append(seconds)
        self.next = j + 1

    def remaining(self) -> float | None:
        """Seconds left, or None before any iteration was measured."""
        if not self.warm and not self.later:
            return None
        # A run shorter than the warm-up ends inside it.
        left_warm = max(0, min(self.warmup.iterations, self.iterations) - self.next)
        left_later = self.iterations - max(self.next, self.warmup.iterations)
        # A recent window: the first iterations also pay for imports and JIT warm-up.
        recent = self.later[-10:] or self.later_predicted[-10:]
        per_later = sum(recent) / len(recent)
        per_warm = sum(self.warm[-3:]) / len(self.warm[-3:]) if self.warm else per_later
        return left_warm * per_warm + max(0, left_later) * per_later


class _BarOwner:
    """What the three displays share: an optional tqdm bar, ended by :meth:`close`."""

    bar: Any = None

    def close(self) -> None:
        """End the bar (if any)."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None


class RunProgress(_BarOwner):
    """Progress of a policy-gradient run over environment steps.

    On a terminal: a tqdm bar with the ETA of :class:`IterationEta`. Elsewhere (nohup,
    Slurm, a pipe), where tqdm's carriage returns would join every frame into one line:
    one plain line every ``log_every`` iterations, and after the last.
    """

    def __init__(self, total_steps: int, iterations: int, warmup: Warmup, quiet: bool,
                 log_every: int = 1, stream: TextIO | None = None, tty: bool | None = None,
                 start_iteration: int = 0, start_steps: int = 0,
                 started: float | None = None, show_alpha: bool = True) -> None:
        # alpha is shown only for methods with a BC term (ppo and gail have none)
        self.show_alpha = show_alpha
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self.quiet, self.log_every = quiet, max(1, log_every)
        self.total, self.iterations = total_steps, iterations
        self.eta = IterationEta(iterations, warmup, start_iteration)
        self.warmup = warmup
        self.done = start_steps
        self.last_return: float | None = None
        # ``started`` (a time.monotonic()) lets "elapsed" count from an earlier phase.
        self.started = time.monotonic() if started is None else started
        self.bar = None
        if self.tty and not quiet:
            from tqdm import tqdm

            self.bar = tqdm(total=total_steps, initial=start_steps, unit="step",
                            file=self.stream, dynamic_ncols=True, mininterval=0.5,
                            unit_scale=True,
                            bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}{postfix}]")

    def _fields(self, row: dict[str, Any]) -> dict[str, str]:
        post: dict[str, str] = {}
        if self.last_return is not None:
            post["return"] = f"{self.last_return:.1f}"
        if self.show_alpha:
            post["alpha"] = f"{row['alpha']:.3f}"
        if row.get("eval_return") is not None:
            post["eval"] = f"{row['eval_return']:.1f}"
        if row.get("disc_acc_expert") is not None and row.get("disc_acc_policy") is not None:
            post["D_acc"] = f"{(row['disc_acc_expert'] + row['disc_acc_policy']) / 2:.2f}"
        post["sps"] = f"{row['steps_per_s']:.0f}"
        left = self.eta.remaining()
        j = int(row["iteration"])
        warm = min(self.warmup.iterations, self.iterations)
        if j + 1 < warm:
            post["phase"] = f"D warm-up {j + 1}/{warm}"
        if left is not None:
            post["eta"] = _clock(left)
        return post

    def __call__(self, row: dict[str, Any]) -> None:
        """Show one iteration's metrics row."""
        self.eta.add(row)
        steps = int(row["env_steps"])
        if row.get("episode_return") is not None:
            self.last_return = float(row["episode_return"])
        post = self._fields(row)
        if self.bar is not None:
            self.bar.update(steps - self.done)
            # "k v, ..." after the elapsed time; tqdm's own ETA assumes a constant rate.
            # (No leading ", ": tqdm puts one before a postfix itself.)
            self.bar.set_postfix_str(", ".join(f"{k} {v}" for k, v in post.items()),
                                     refresh=True)
        elif not self.quiet:
            j = int(row["iteration"])
            if (j + 1) % self.log_every == 0 or j + 1 == self.iterations:
                pct = 100.0 * steps / self.total if self.total else 100.0
                self.stream.write(
                    f"iter {j + 1}/{self.iterations}  steps {_steps(steps)}/"
                    f"{_steps(self.total)} ({pct:.1f} %)  "
                    + "  ".join(f"{k} {v}" for k, v in post.items())
                    + f"  elapsed {_clock(time.monotonic() - self.started)}\n")
                self.stream.flush()
        self.done = steps


class EpochProgress(_BarOwner):
    """Supervised BC by epoch: the epoch, both losses, the best validation loss so far and
    how close early stopping is. The bar has no fixed end (BC usually stops early); it
    shows the maximum instead."""

    def __init__(self, max_epochs: int, patience: int, quiet: bool, log_every: int = 1,
                 stream: TextIO | None = None, tty: bool | None = None,
                 label: str = "") -> None:
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self.quiet, self.log_every = quiet, max(1, log_every)
        self.max_epochs, self.patience = max_epochs, patience
        # Put before each line (and as the bar's description): names a phase of a longer
        # run, e.g. bc-pretrain-gail's "BC pretraining: ".
        self.label = label
        self.started = time.monotonic()
        self.bar = None
        if self.tty and not quiet:
            from tqdm import tqdm

            self.bar = tqdm(total=None, unit="epoch", file=self.stream, dynamic_ncols=True,
                            mininterval=0.5, desc=label or None,
                            bar_format="{desc}{n_fmt} epochs [{elapsed}{postfix}]")

    def __call__(self, row: dict[str, Any]) -> None:
        """Show one epoch (a row with ``bc_loss``, ``val_loss``, ``best_val_loss``,
        ``best_epoch`` and ``rises``)."""
        epoch = int(row["iteration"])
        text = (f"train {row['bc_loss']:.4f}, val {row['val_loss']:.4f}, best val "
                f"{row['best_val_loss']:.4f} (epoch {int(row['best_epoch']) + 1}), rises "
                f"{int(row['rises'])}/{self.patience}, max {self.max_epochs} epochs")
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix_str(text, refresh=True)  # (tqdm adds the ", " before it)
        elif not self.quiet and ((epoch + 1) % self.log_every == 0):
            self.stream.write(f"{self.label}epoch {epoch + 1}  {text}  elapsed "
                              f"{_clock(time.monotonic() - self.started)}\n")
            self.stream.flush()


class PretrainProgress:
    """A run that pretrains by BC before its loop (bc-pretrain-gail): the BC epochs through
    :meth:`epoch` (an :class:`EpochProgress` labelled "BC pretraining: "), then the
    iterations through ``__call__`` (a :class:`RunProgress`).

    The loop's display is made at its first iteration, when the BC one is closed: on a
    terminal two bars at once would stack, and the loop's would sit still through BC. The
    "elapsed" of its plain lines still counts from the start, BC included (a terminal bar's
    clock starts with its own phase). A resumed run skips BC and goes straight to the
    iterations.
    """

    def __init__(self, epochs: EpochProgress, make_run: Callable[[float], RunProgress]
                 ) -> None:
        """``make_run(started)`` builds the loop's display, with ``started`` for its
        elapsed time."""
        self.epochs, self.make_run = epochs, make_run
        self.started = time.monotonic()
        self.run: RunProgress | None = None

    def epoch(self, row: dict[str, Any]) -> None:
        """Show one BC pretraining epoch (a row as :meth:`EpochProgress.__call__` takes)."""
        self.epochs(row)

    def __call__(self, row: dict[str, Any]) -> None:
        """Show one iteration's metrics row (the first one ends the BC display)."""
        if self.run is None:
            self.epochs.close()
            self.run = self.make_run(self.started)
        self.run(row)

    def close(self) -> None:
        """End whichever bar is open."""
        self.epochs.close()
        if self.run is not None:
            self.run.close()


class EvalProgress(_BarOwner):
    """The final evaluation, episode by episode: a bar on a terminal, else one line at the
    start and one at the end (evaluations are short; one line per episode would be noise)."""

    def __init__(self, episodes: int, quiet: bool, stream: TextIO | None = None,
                 tty: bool | None = None) -> None:
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self.episodes, self.quiet = episodes, quiet
        self.returns: list[float] = []
        self.started = time.monotonic()
        self.bar = None
        if quiet:
            return
        if self.tty:
            from tqdm import tqdm

            self.bar = tqdm(total=episodes, unit="episode", desc="evaluating",
                            file=self.stream, dynamic_ncols=True, mininterval=0.2)
        else:
            self.stream.write(f"evaluating: {episodes} episodes ...\n")
            self.stream.flush()

    def __call__(self, episode: int, episode_return: float) -> None:
        """One finished evaluation episode."""
        self.returns.append(episode_return)
        mean = sum(self.returns) / len(self.returns)
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix_str(f"mean return {mean:.1f}", refresh=True)
        elif not self.quiet and len(self.returns) == self.episodes:
            self.stream.write(f"evaluated {self.episodes} episodes in "
                              f"{_clock(time.monotonic() - self.started)}\n")
            self.stream.flush()

