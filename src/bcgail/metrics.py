"""The run's curve: ``metrics.csv`` (one row per iteration) and TensorBoard events."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

import numpy as np

from bcgail.utils.atomic import DISK_FULL, DiskFullError, write_atomic
from bcgail.utils.packed_csv import packed_path, unpack_csv

COLUMNS = ["iteration", "env_steps", "episode_return", "episodes", "alpha", "policy_loss",
           "value_loss", "bc_loss", "entropy", "approx_kl", "disc_loss", "disc_acc_expert",
           "disc_acc_policy", "reward_mean", "lr", "steps_per_s", "time_collect",
           "time_reward", "time_update", "wall_time", "critic_gap"]
# How long things took: machine noise, not results (a run repeated gives other values);
# archives keep them to float32 precision, every other column exactly.
TIMING_COLUMNS = ("steps_per_s", "time_collect", "time_reward", "time_update", "wall_time")
# Supervised BC logs epochs, not iterations: only the columns that mean something there
# (``iteration`` is the epoch; ``env_steps`` stays 0, BC takes no env steps).
BC_COLUMNS = ["iteration", "env_steps", "alpha", "bc_loss", "val_loss", "best_val_loss",
              "wall_time"]


class MetricsLogger:
    """Keeps ``metrics.csv`` and TensorBoard scalars under ``out_dir`` up to date.

    Each row is appended as one line and flushed. (Rewriting the whole file per row, as
    this once did, costs time that grows with the run: 170-271 ms per row at the 14,648
    rows of a 30M-step grid run, more than the iteration itself.) A line cut short by a crash is
    not a row: :func:`read_metrics` drops an unterminated last line, and a resumed run
    rewrites the file from its checkpoint's rows first. Rows already in the file (a
    resumed run) are kept; a file whose header is not ``columns`` is rewritten once with
    them. Missing values are written as empty cells.
    """

    def __init__(self, out_dir: str | Path, tensorboard: bool = True,
                 columns: list[str] | None = None) -> None:
        self.path = Path(out_dir) / "metrics.csv"
        self.columns = COLUMNS if columns is None else columns
        self.rows: list[dict[str, Any]] = read_metrics(self.path) if self.path.exists() else []
        if not self.path.exists() or _header(self.path) != self.columns:
            write_rows(self.path, self.rows, self.columns)
        self._tb = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self._tb = SummaryWriter(log_dir=str(Path(out_dir) / "tensorboard"))

    def log(self, row: dict[str, Any], step: int | None = None) -> None:
        """Add one iteration's metrics; TensorBoard's x axis is ``step`` if given (BC's
        epoch), else the row's env steps."""
        clean = {k: ("" if v is None or (isinstance(v, float) and math.isnan(v)) else v)
                 for k, v in row.items() if k in self.columns}
        self.rows.append(clean)
        text = io.StringIO()
        csv.DictWriter(text, fieldnames=self.columns).writerow(clean)
        try:
            # One write of the whole line (buffered, then flushed on close).
            with open(self.path, "a", newline="") as f:
                f.write(text.getvalue())
        except OSError as exc:
            if exc.errno in DISK_FULL:
                raise DiskFullError(self.path) from None
            raise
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
    """The rows of a ``metrics.csv`` as dicts of strings, without an unterminated last
    line (one cut short by a crash, or being appended as this reads).

    Where only the packed form is there (``metrics.npz``: an archived run, see
    :mod:`bcgail.utils.packed_csv`), its rows are read instead.
    """
    path = Path(path)
    if not path.exists() and packed_path(path).is_file():
        return list(csv.DictReader(io.StringIO(unpack_csv(packed_path(path)), newline="")))
    with open(path, newline="") as f:
        text = f.read()
    if text and not text.endswith("\n"):
        text = text[:text.rfind("\n") + 1]
    return list(csv.DictReader(io.StringIO(text, newline="")))


def has_table(path: str | Path) -> bool:
    """Whether the CSV table ``path`` is there, as text or packed."""
    return Path(path).is_file() or packed_path(Path(path)).is_file()


def _header(path: Path) -> list[str]:
    with open(path, newline="") as f:
        return next(csv.reader(f), [])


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
