"""Does a change move any result? Fingerprints of short runs, to compare across commits.

A refactor must leave every run bitwise the same. This script trains a fixed set of short
runs (below) with ``bcgail train`` in fresh subprocesses and records, per run, the SHA-256
of its ``metrics.csv`` without the timing columns and of every tensor of its ``policy.pt``
(weights and observation filter). Run it on the code before and after a change and
compare:

    git worktree add --detach /tmp/before HEAD~1
    PYTHONPATH=/tmp/before/src python benchmarks/bitwise.py --out /tmp/before.json
    python benchmarks/bitwise.py --out /tmp/after.json --against /tmp/before.json

``--against`` prints one line per run, ``same`` or what differs, and exits 1 if anything
does. ``--only NAME,...`` runs a subset. All runs take about 10 minutes on a 2-core CPU.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import io
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TIMING = {"steps_per_s", "time_collect", "time_reward", "time_update", "wall_time"}
PARALLEL = ["--set", "disc_reward_timing=before", "--set", "parallel_critic=true"]

# name: (algo, env, env steps, extra flags). Steps are whole iterations: Hopper 8 x 2048
# per iteration, Key-Door 64 x 32, CarRacing 8 x 128.
RUNS: dict[str, tuple[str, str, int, list[str]]] = {
    "hopper-bc-gail": ("bc-gail", "Hopper-v5", 20 * 16_384, []),
    **{f"keydoor-{algo}": (algo, "KeyDoorRef-8x8-v0", 20 * 2_048, [])
       for algo in ("gail", "bc-gail", "bc-pretrain-gail", "reinforce")},
    **{f"keydoor-{algo}-parallel": (algo, "KeyDoorRef-8x8-v0", 20 * 2_048, PARALLEL)
       for algo in ("gail", "bc-gail", "bc-pretrain-gail")},
    "carracing-bc-gail": ("bc-gail", "CarRacingFast-v0", 3 * 1_024, []),
    "hopper-bc": ("bc", "Hopper-v5", 0, ["--set", "bc_epochs=20"]),
    "hopper-red": ("red", "Hopper-v5", 3 * 16_384, ["--set", "red_epochs=5"]),
    "hopper-sail": ("sail", "Hopper-v5", 3 * 16_384, []),
}


def fingerprint(run_dir: Path) -> dict[str, str]:
    """SHA-256 of the run's metrics without timings, and of each policy tensor."""
    import torch

    with open(run_dir / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    text = io.StringIO()
    for row in rows:
        text.write(",".join(f"{k}={v}" for k, v in row.items() if k not in TIMING) + "\n")
    out = {"metrics": hashlib.sha256(text.getvalue().encode()).hexdigest(),
           "metrics_rows": str(len(rows))}
    state = torch.load(run_dir / "policy.pt", map_location="cpu", weights_only=True)
    for name, value in sorted(_flatten(state).items()):
        data = value.numpy().tobytes() if isinstance(value, torch.Tensor) else repr(value)
        out[f"policy/{name}"] = hashlib.sha256(
            data if isinstance(data, bytes) else data.encode()).hexdigest()
    return out


def _flatten(tree: object, prefix: str = "") -> dict[str, object]:
    if isinstance(tree, dict):
        flat: dict[str, object] = {}
        for k, v in tree.items():
            flat.update(_flatten(v, f"{prefix}{k}/"))
        return flat
    return {prefix.rstrip("/"): tree}


def train(name: str, root: Path) -> tuple[dict[str, str], float]:
    """Run ``name`` into ``root/name``; its fingerprint and wall time."""
    algo, env, steps, extra = RUNS[name]
    out = root / name
    command = [sys.executable, "-m", "bcgail", "train", "--algo", algo, "--env", env,
               "--seed", "0", "--out", str(out), "--no-tensorboard", "--quiet", *extra]
    if steps:
        command += ["--steps", str(steps)]
    start = time.perf_counter()
    proc = subprocess.run(command, capture_output=True, text=True,
                          env={**os.environ, "PYTHONHASHSEED": "0"})
    if proc.returncode != 0:
        raise SystemExit(f"error: {name} failed (exit {proc.returncode}): "
                         f"{proc.stderr.strip().splitlines()[-1:]}")
    return fingerprint(out), time.perf_counter() - start


def compare(now: dict, before: dict) -> list[str]:
    """One line per run of ``now``: ``same``, or the entries that differ."""
    lines = []
    for name, prints in now.items():
        old = before.get(name)
        if old is None:
            lines.append(f"{name}: not in the reference")
            continue
        diff = sorted(k for k in set(prints) | set(old) if prints.get(k) != old.get(k))
        lines.append(f"{name}: same" if not diff else f"{name}: DIFFERS in {', '.join(diff)}")
    return lines


def main() -> int:
    """Fingerprint the runs; compare with a reference if given."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="JSON file for the fingerprints")
    parser.add_argument("--against", default=None, help="fingerprints to compare with")
    parser.add_argument("--only", default=None, help="comma-separated run names")
    args = parser.parse_args()
    names = args.only.split(",") if args.only else list(RUNS)
    unknown = [n for n in names if n not in RUNS]
    if unknown:
        print(f"error: unknown runs {unknown}; choose from {', '.join(RUNS)}", file=sys.stderr)
        return 2
    prints: dict[str, dict[str, str]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            prints[name], seconds = train(name, Path(tmp))
            print(f"{name}: {seconds:.0f} s", flush=True)
    Path(args.out).write_text(json.dumps(prints, indent=1, sort_keys=True) + "\n")
    if args.against is None:
        return 0
    lines = compare(prints, json.loads(Path(args.against).read_text()))
    print("\n".join(lines))
    return 1 if any("same" not in line for line in lines) else 0


if __name__ == "__main__":
    sys.exit(main())
