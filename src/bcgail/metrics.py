"""The run's curve: ``metrics.csv`` (one row per iteration) and TensorBoard events."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from bcgail.atomic import write_atomic

COLUMNS = ["iteration", "env_steps", "episode_return", "episodes", "alpha", "policy_loss",
           "value_loss", "bc_loss", "entropy", "approx_kl", "disc_loss", "disc_acc_expert",
           "disc_acc_policy", "reward_mean", "lr", "steps_per_s", "time_collect",
           "time_reward", "time_update", "wall_time", "critic_gap"]
# Supervised BC logs epochs, not iterations: only the columns that mean something there
# (``iteration`` is the epoch; ``env_steps`` stays 0, BC takes no env steps).
BC_COLUMNS = ["iteration", "env_steps", "alpha", "bc_loss", "val_loss", "best_val_loss",
              "wall_time"]


class MetricsLogger:
    """Keeps ``metrics.csv`` and TensorBoard scalars under ``out_dir`` up to date.

    The CSV is rewritten atomically after every row (it is small), so a reader or a
    resumed run never sees a half-written line. Rows already in the file (a resumed run)
    are kept. Missing values are written as empty cells.
    """

    def __init__(self, out_dir: str | Path, tensorboard: bool = True,
                 columns: list[str] | None = None) -> None:
        self.path = Path(out_dir) / "metrics.csv"
        self.columns = COLUMNS if columns is None else columns
        self.rows: list[dict[str, Any]] = read_metrics(self.path) if self.path.exists() else []
        self._tb = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self._tb = SummaryWriter(log_dir=str(Path(out_dir) / "tensorboard"))

    def log(self, row: dict[str, Any], step: int | None = None) -> None:
        """Add one iteration's metrics; TensorBoard's x axis is ``step`` if given (BC's
        epoch), else the row's env steps."""
        self.rows.append({k: ("" if v is None or (isinstance(v, float) and math.isnan(v))
                              else v) for k, v in row.items() if k in self.columns})
        write_rows(self.path, self.rows, self.columns)
        if self._tb is not None:
            step = int(row["env_steps"]) if step is None else step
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


def steps_to_reach(steps: np.ndarray, curve: np.ndarray, threshold: float) -> int | None:
    """Env steps at the first point of ``curve`` at or above ``threshold``, or None if none
    is (sample efficiency, method.md section 6).

    ``curve[i]`` is the training return (raw or normalised, smoothed or not) measured at
    ``steps[i]``; NaN where there is none, which never counts as reached.
    """
    hits = np.flatnonzero(np.asarray(curve, dtype=np.float64) >= threshold)
    return int(steps[hits[0]]) if len(hits) else None


def write_rows(path: Path, rows: list[dict[str, Any]], columns: list[str] | None = None
               ) -> None:
    """Write ``rows`` as ``metrics.csv`` (header ``columns``, default ``COLUMNS``)
    atomically."""

    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=COLUMNS if columns is None else columns)
            writer.writeheader()
            writer.writerows(rows)

    write_atomic(path, write)


def truncate_metrics(path: Path, keep_iterations: int) -> None:
    """Keep only the rows of iterations ``< keep_iterations``; no file, no-op."""
    if path.exists():
        rows = read_metrics(path)
        # Keep the file's own header (a BC run's has BC_COLUMNS).
        columns = list(rows[0]) if rows else None
        write_rows(path, [r for r in rows if int(r["iteration"]) < keep_iterations], columns)
