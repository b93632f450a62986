"""The run's curve: ``metrics.csv`` (one row per iteration) and TensorBoard events."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

from bcgail.atomic import write_atomic

COLUMNS = ["iteration", "env_steps", "episode_return", "episodes", "alpha", "policy_loss",
           "value_loss", "bc_loss", "entropy", "approx_kl", "disc_loss", "disc_acc_expert",
           "disc_acc_policy", "reward_mean", "lr", "steps_per_s", "time_collect",
           "time_reward", "time_update", "wall_time", "critic_gap"]


class MetricsLogger:
    """Keeps ``metrics.csv`` and TensorBoard scalars under ``out_dir`` up to date.

    The CSV is rewritten atomically after every row (it is small), so a reader or a
    resumed run never sees a half-written line. Rows already in the file (a resumed run)
    are kept. Missing values are written as empty cells.
    """

    def __init__(self, out_dir: str | Path, tensorboard: bool = True) -> None:
        self.path = Path(out_dir) / "metrics.csv"
        self.rows: list[dict[str, Any]] = read_metrics(self.path) if self.path.exists() else []
        self._tb = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self._tb = SummaryWriter(log_dir=str(Path(out_dir) / "tensorboard"))

    def log(self, row: dict[str, Any]) -> None:
        """Add one iteration's metrics."""
        self.rows.append({k: ("" if v is None or (isinstance(v, float) and math.isnan(v))
                              else v) for k, v in row.items() if k in COLUMNS})
        write_rows(self.path, self.rows)
        if self._tb is not None:
            step = int(row["env_steps"])
            for k, v in row.items():
                if k not in ("iteration", "env_steps") and isinstance(v, (int, float)) \
                        and not (isinstance(v, float) and math.isnan(v)):
                    self._tb.add_scalar(k, v, step)

    def close(self) -> None:
        """Flush and close the TensorBoard writer."""
        if self._tb is not None:
            self._tb.close()


def read_metrics(path: str | Path) -> list[dict[str, str]]:
    """The rows of a ``metrics.csv`` as dicts of strings."""
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def steps_to_reach(rows: list[dict[str, str]], threshold: float) -> int | None:
    """Env steps at the end of the first iteration whose mean training-episode return
    reached ``threshold``, or None if none did (sample efficiency, method.md section 6)."""
    for row in rows:
        if row["episode_return"] and float(row["episode_return"]) >= threshold:
            return int(row["env_steps"])
    return None


def write_rows(path: Path, rows: list[dict[str, Any]]) -> None:
    """Write ``rows`` as ``metrics.csv`` (header ``COLUMNS``) atomically."""

    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=COLUMNS)
            writer.writeheader()
            writer.writerows(rows)

    write_atomic(path, write)


def truncate_metrics(path: Path, keep_iterations: int) -> None:
    """Keep only the rows of iterations ``< keep_iterations``; no file, no-op."""
    if path.exists():
        write_rows(path, [r for r in read_metrics(path) if int(r["iteration"]) < keep_iterations])
