"""Keep a suite's finished runs small enough to commit beside its report.

A suite directory holds checkpoints and TensorBoard logs (megabytes per run) that a
report does not need. :func:`save_runs` copies what it does need, for each finished run
(``config.json``, ``final.json``, and ``metrics.csv`` and BC's ``bc_history.csv`` packed
by column as ``.npz``, a seventh of their size: :mod:`bcgail.utils.packed_csv`; timings
to float32 precision, every other cell exactly), and the
trained agent (``policy.pt``: weights and observation filter, about 50 kB for the MuJoCo
MLPs; ``policy_best.pt`` too where the run evaluated during training), with the suite's
``.suite/`` description, into a directory that is itself a suite directory:

- ``bcgail report ARCHIVE`` rebuilds the report from it;
- ``bcgail eval ARCHIVE/ENV/METHOD/seedK`` re-evaluates a published agent (``--video``
  too), from any clone;
- copied back into a runner's ``--out`` (``cp -r ARCHIVE/. OUT/``), it lets ``bcgail run``
  skip those runs and do only the rest, on another machine or in a later session.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from bcgail.errors import UserError
from bcgail.metrics import TIMING_COLUMNS
from bcgail.utils.atomic import write_atomic
from bcgail.utils.packed_csv import pack_csv, packed_path

# What a finished run keeps: enough for the report, for the runner to count it done, and
# to act again (the published agent).
RUN_FILES = ("config.json", "final.json", "metrics.csv", "bc_history.csv", "policy.pt",
             "policy_best.pt")
# Kept packed (exact but for the timings; checked as packed), which readers take in place
# of the CSV.
PACKED = ("metrics.csv", "bc_history.csv")


def _keep_packed(source: Path, target: Path) -> None:
    """``source`` (a CSV, or its packed form in an archive saved again) packed at
    ``target``'s packed path, replacing an older copy in either form."""
    packed = packed_path(target)
    if source.is_file():
        data = pack_csv(source.read_bytes().decode(), approximate=TIMING_COLUMNS)
        write_atomic(packed, lambda tmp: tmp.write_bytes(data))
    elif packed_path(source).is_file() and packed_path(source).resolve() != packed.resolve():
        shutil.copy2(packed_path(source), packed)
    else:
        return
    target.unlink(missing_ok=True)


def pack_archive(root: Path) -> int:
    """Pack, in place, every ``metrics.csv`` and ``bc_history.csv`` under the archive
    ``root`` (one saved before archives were packed); returns how many were packed."""
    count = 0
    for name in PACKED:
        for path in sorted(root.rglob(name)):
            _keep_packed(path, path)
            count += 1
    return count


def save_runs(root: Path, dest: Path) -> list[str]:
    """Copy the finished runs of the suite in ``root`` into ``dest``; return their keys.

    Runs already in ``dest`` are replaced by ``root``'s copy; runs only in ``dest`` (an
    earlier stage saved from another machine) stay, and ``dest``'s run list keeps them.
    """
    meta_path = root / ".suite" / "suite.json"
    if not meta_path.is_file():
        raise UserError(f"{root} holds no suite (no .suite/suite.json); pass the --out of "
                        "`bcgail run`")
    if dest.resolve() == root.resolve():
        raise UserError(f"--save-runs {dest} is the suite directory itself; name another")
    meta = json.loads(meta_path.read_text())
    saved = []
    for key in meta["runs"]:
        run = root / key
        if not (run / "final.json").is_file():
            continue
        target = dest / key
        target.mkdir(parents=True, exist_ok=True)
        for name in RUN_FILES:
            if name in PACKED:
                _keep_packed(run / name, target / name)
            elif (run / name).is_file():
                shutil.copy2(run / name, target / name)
        config = root / ".suite" / f"{key}.json"
        if config.is_file():
            (dest / ".suite" / key).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(config, dest / ".suite" / f"{key}.json")
        saved.append(key)
    old = dest / ".suite" / "suite.json"
    earlier = json.loads(old.read_text()).get("runs", []) if old.is_file() else []
    (dest / ".suite").mkdir(parents=True, exist_ok=True)
    merged = {**meta, "runs": list(dict.fromkeys(list(earlier) + list(meta["runs"])))}
    old.write_text(json.dumps(merged, indent=2, sort_keys=True) + "\n")
    return saved
