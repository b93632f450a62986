"""Paper-style reports of a suite's runs: ``report.md`` and one curve figure per task.

- A Table-1-style table: per task and method, mean +- std return over the pooled final
  evaluation episodes of every seed, with the expert and random anchors.
- Expert-normalised scores ``(R - R_random) / (R_expert - R_random)``, and per method the
  interquartile mean with a 95 % stratified-bootstrap confidence interval over tasks and
  seeds, computed with ``rliable``.
- Sample efficiency: the environment steps at which the training curve (mean return of
  the episodes that ended in the last 5 iterations, normalised) first reaches 0.9, as the median over
  the seeds that got there and how many did; and the area under the normalised curve
  (its mean over the run's steps, 1.0 = expert level from the first step).
- Reward curves per task: mean over seeds and a min-max band, one line per method.
"""

from __future__ import annotations

import csv
import json
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bcgail.atomic import write_atomic
from bcgail.errors import UserError
from bcgail.paper import paper_normalised

TARGET = 0.9  # the normalised score that counts as "reached the expert"


@dataclass
class RunResult:
    """What a report needs from one finished run."""

    task: str
    method: str
    seed: int
    returns: list[float]
    expert: float | None
    random: float | None
    steps: np.ndarray  # env steps per iteration
    curve: np.ndarray  # training return per iteration (NaN where no episode ended)
    budget: int
    episodes: np.ndarray | None = None  # episodes that ended in each iteration

    @property
    def trains_in_env(self) -> bool:
        """Whether the run has a training curve (BC is fitted offline and has none)."""
        return bool(len(self.steps) and self.steps.max() > 0)

    def normalise(self, x: np.ndarray | float) -> np.ndarray | float:
        """Expert-normalised value(s); NaN without anchors."""
        if self.expert is None or self.random is None or self.expert == self.random:
            return np.asarray(x, dtype=float) * np.nan
        return (np.asarray(x, dtype=float) - self.random) / (self.expert - self.random)


def _read_curve(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    steps, values, counts = [], [], []
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            if not row.get("env_steps"):
                continue
            steps.append(int(float(row["env_steps"])))
            values.append(float(row["episode_return"]) if row.get("episode_return") else np.nan)
            counts.append(float(row["episodes"]) if row.get("episodes") else 1.0)
    return np.asarray(steps), np.asarray(values), np.asarray(counts)


def load_results(root: Path) -> tuple[dict[str, Any], list[RunResult], list[str]]:
    """The suite's description, its finished runs, and the keys of unfinished ones."""
    meta_path = root / ".suite" / "suite.json"
    if not meta_path.is_file():
        raise UserError(f"{root} holds no suite (no .suite/suite.json); pass the --out of "
                        "`bcgail run`")
    meta = json.loads(meta_path.read_text())
    results, missing = [], []
    for key in meta["runs"]:
        run = root / key
        task, method, seed = key.rsplit("/", 2)
        if not (run / "final.json").is_file():
            missing.append(key)
            continue
        final = json.loads((run / "final.json").read_text())
        config = json.loads((run / "config.json").read_text())
        steps, curve, counts = _read_curve(run / "metrics.csv")
        results.append(RunResult(task, method, int(seed.removeprefix("seed")),
                                 [float(r) for r in final["returns"]],
                                 final.get("expert_return"), final.get("random_return"),
                                 steps, curve, int(config["steps"]), counts))
    return meta, results, missing


def _share_anchors(results: list[RunResult]) -> None:
    """Runs without demonstrations (an RL baseline) take their task's anchors."""
    anchors: dict[str, tuple[float, float]] = {}
    for r in results:
        if r.expert is not None and r.random is not None:
            anchors.setdefault(r.task, (r.expert, r.random))
    for r in results:
        if (r.expert is None or r.random is None) and r.task in anchors:
            r.expert, r.random = anchors[r.task]


def _pick(wanted: Sequence[str] | None, present: list[str], what: str) -> list[str]:
    """``wanted`` in its own order, refusing names no directory has; else ``present``."""
    if wanted is None:
        return present
    unknown = [w for w in wanted if w not in present]
    if unknown:
        raise UserError(f"no runs of {what} {', '.join(unknown)}; the directories have: "
                        f"{', '.join(present)}")
    return list(dict.fromkeys(wanted))


def collect_results(roots: Sequence[Path], tasks: Sequence[str] | None = None,
                    methods: Sequence[str] | None = None
                    ) -> tuple[list[dict[str, Any]], list[RunResult], list[str],
                               list[str], list[str]]:
    """Finished runs of one or more suite directories, kept to ``tasks`` and ``methods``.

    Returns the suites' descriptions, the runs, the unfinished keys, and the tasks and
    methods in report order. A (task, method, seed) found in two directories is refused:
    a report pools seeds, and the same seed twice would count one run double.
    """
    metas, pooled, missing = [], [], []
    for root in roots:
        meta, results, unfinished = load_results(root)
        metas.append(meta)
        pooled += results
        missing += unfinished
    # Names come from unfinished runs too, so that a filter may name a task not yet run.
    unfinished_keys = {k: tuple(k.rsplit("/", 2)[:2]) for k in missing}
    keys = [(r.task, r.method) for r in pooled] + list(unfinished_keys.values())
    task_names = _pick(tasks, list(dict.fromkeys(k[0] for k in keys)), "task")
    method_names = _pick(methods, list(dict.fromkeys(k[1] for k in keys)), "method")
    kept = [r for r in pooled if r.task in task_names and r.method in method_names]
    seen: set[tuple[str, str, int]] = set()
    for r in kept:
        if (r.task, r.method, r.seed) in seen:
            raise UserError(f"{r.task}/{r.method}/seed{r.seed} is in more than one directory; "
                            "keep it to one with --tasks / --methods")
        seen.add((r.task, r.method, r.seed))
    if not kept:
        raise UserError(f"{', '.join(map(str, roots))}: no finished runs yet; run "
                        "`bcgail run` first")
    missing = [k for k, (t, m) in unfinished_keys.items()
               if t in task_names and m in method_names]
    _share_anchors(kept)
    return (metas, kept, missing, [t for t in task_names if any(r.task == t for r in kept)],
            [m for m in method_names if any(r.method == m for r in kept)])


def smooth(curve: np.ndarray, window: int, counts: np.ndarray | None = None) -> np.ndarray:
    """Mean return of the episodes that ended in the last ``window`` iterations, each
    episode counted once (``counts``: episodes per iteration; 1 each if not given).

    NaN until ``window`` iterations have passed: the first iteration only sees the
    episodes that ended early, which in the grid world are the successes (a BC-pretrained
    policy "reached" 100 % at 2,048 steps that way). Where a full window holds no
    episode, the last value carries on.
    """
    ended = ~np.isnan(curve)
    weights = np.where(ended, 1.0 if counts is None else counts, 0.0)
    totals = np.concatenate([[0.0], np.cumsum(np.where(ended, curve, 0.0) * weights)])
    sizes = np.concatenate([[0.0], np.cumsum(weights)])
    window = max(1, min(window, len(curve)))
    out = np.full(len(curve), np.nan)
    last = np.nan
    for i in range(window - 1, len(curve)):
        n = sizes[i + 1] - sizes[i + 1 - window]
        if n > 0:
            last = (totals[i + 1] - totals[i + 1 - window]) / n
        out[i] = last
    return out


def first_reach(r: RunResult, window: int) -> int | None:
    """Env steps at which the smoothed normalised training curve first reaches TARGET."""
    norm = r.normalise(smooth(r.curve, window, r.episodes))
    hits = np.flatnonzero(norm >= TARGET)
    return int(r.steps[hits[0]]) if len(hits) else None


def area_under_curve(r: RunResult, window: int) -> float:
    """Mean of the smoothed normalised training curve over the run's env steps."""
    if not r.trains_in_env:
        return math.nan
    norm = np.nan_to_num(r.normalise(smooth(r.curve, window, r.episodes)), nan=0.0)
    if len(norm) < 2:
        return float(norm.mean())
    return float(np.trapezoid(norm, r.steps) / (r.steps[-1] - r.steps[0]))


def iqm_intervals(scores: dict[str, np.ndarray], reps: int = 2000, seed: int = 0
                  ) -> dict[str, tuple[float, float, float]]:
    """rliable's IQM and 95 % stratified-bootstrap CI per method (``(runs, tasks)`` arrays).

    The bootstrap is seeded, so that rerunning a report's command gives the same file."""
    try:
        from rliable import library as rly
        from rliable import metrics
    except ImportError:
        raise UserError("reports need rliable: pip install 'bcgail[report]'") from None
    # rliable 1.2 draws its resamples from NumPy's global generator (its random_state
    # argument does not reach them), so seed that one here and put it back afterwards.
    saved = np.random.get_state()
    np.random.seed(seed)
    try:
        point, interval = rly.get_interval_estimates(
            scores, lambda x: np.array([metrics.aggregate_iqm(x)]), reps=reps)
    finally:
        np.random.set_state(saved)
    return {m: (float(point[m][0]), float(interval[m][0][0]), float(interval[m][1][0]))
            for m in scores}


def _fmt(x: float | None, digits: int = 1) -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else \
        f"{x:.{digits}f}"


def _digits(values: list[float]) -> int:
    scale = max((abs(v) for v in values if math.isfinite(v)), default=1.0)
    return 3 if scale < 2 else (2 if scale < 20 else 1)


def plot_curves(results: list[RunResult], tasks: list[str], methods: list[str], out: Path,
                window: int) -> list[Path]:
    """One PNG per task: mean training return over seeds with a min-max band; a method
    that takes no env steps (bc) is a level line at its final evaluation return."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise UserError("reports need matplotlib: pip install 'bcgail[report]'") from None
    paths = []
    for task in tasks:
        fig, ax = plt.subplots(figsize=(6, 4))
        anchors = None
        for method in methods:
            runs = [r for r in results if r.task == task and r.method == method]
            if not runs:
                continue
            anchors = anchors or (runs[0].expert, runs[0].random)
            color = f"C{methods.index(method) % 10}"  # a method's colour in every figure
            if not any(r.trains_in_env for r in runs):
                # Fitted offline (bc): its final evaluation, as a level to compare with.
                ax.axhline(float(np.mean([x for r in runs for x in r.returns])),
                           color=color, linestyle="-.",
                           linewidth=1.2, label=f"{method} (offline; final evaluation, "
                                                f"{len(runs)} seeds)")
                continue
            n = min(len(r.steps) for r in runs)
            curves = np.stack([smooth(r.curve, window, r.episodes)[:n] for r in runs])
            steps = runs[0].steps[:n]
            with warnings.catch_warnings():
                # Iterations before any episode ended are NaN in every seed.
                warnings.simplefilter("ignore", RuntimeWarning)
                mean = np.nanmean(curves, axis=0)
                low, high = np.nanmin(curves, axis=0), np.nanmax(curves, axis=0)
            ax.plot(steps, mean, color=color, label=f"{method} ({len(runs)} seeds)")
            ax.fill_between(steps, low, high, color=color, alpha=0.15, linewidth=0)
        if anchors and anchors[0] is not None:
            ax.axhline(anchors[0], color="k", linestyle="--", linewidth=1, label="expert")
            ax.axhline(anchors[1], color="grey", linestyle=":", linewidth=1, label="random")
        ax.set_xlabel("environment steps")
        ax.set_ylabel("training episode return")
        ax.set_title(task)
        ax.legend(fontsize=7)
        fig.tight_layout()
        path = out / f"curves-{task}.png"
        write_atomic(path, lambda tmp, fig=fig: fig.savefig(tmp, dpi=110, format="png"))
        plt.close(fig)
        paths.append(path)
    return paths


def paper_section(results: list[RunResult], tasks: list[str], methods: list[str]
                  ) -> list[str]:
    """Our normalised scores beside the paper's Table 1 (each normalised with its own
    expert and random rows), for the tasks and methods the paper has; else nothing."""
    pairs = [(t, m) for t in tasks for m in methods if paper_normalised(t, m) is not None]
    if not pairs:
        return []
    shown = [t for t in tasks if any(p[0] == t for p in pairs)]
    lines = ["## Beside the paper (expert-normalised: ours / paper's Table 1)", "",
             "| method | " + " | ".join(shown) + " |", "|---|" + "---|" * len(shown)]
    for method in methods:
        if all(paper_normalised(t, method) is None for t in shown):
            continue
        cells = []
        for task in shown:
            theirs = paper_normalised(task, method)
            runs = [r for r in results if r.task == task and r.method == method]
            ours = np.mean([float(r.normalise(np.mean(r.returns))) for r in runs]) \
                if runs else math.nan
            cells.append(f"{_fmt(float(ours), 2)} / {_fmt(theirs, 2)}")
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    lines += ["", "The paper's experts are stronger than ours and its budgets are 1M (Hopper), "
              "2M (Reacher) and 3M steps; a suite with smaller budgets compares learning "
              "speed more than final scores.", ""]
    return lines


def write_report(roots: Path | Sequence[Path], out: Path | None = None, window: int = 5,
                 tasks: Sequence[str] | None = None, methods: Sequence[str] | None = None
                 ) -> Path:
    """Write ``report.md`` and the curve figures for the suite(s) in ``roots``.

    Several directories are pooled (e.g. an ablation beside the baselines of another
    suite); ``tasks`` and ``methods`` keep only those, in that order.
    """
    roots = [roots] if isinstance(roots, Path) else list(roots)
    metas, results, missing, tasks, methods = collect_results(roots, tasks, methods)
    out = roots[0] if out is None else out
    out.mkdir(parents=True, exist_ok=True)
    lines = [f"# {' + '.join(m['name'] for m in metas)}", ""]
    for meta, root in zip(metas, roots):
        lines.append(f"- {root}: {meta.get('description', '')}" if len(roots) > 1
                     else meta.get("description", ""))
    lines += ["", f"{len(results)} finished runs"
             + (f"; {len(missing)} not finished: {', '.join(missing[:6])}"
                + (", ..." if len(missing) > 6 else "") if missing else ""),
             "", "## Final return (mean +- std over the pooled evaluation episodes)", ""]
    lines.append("| method | " + " | ".join(tasks) + " |")
    lines.append("|---|" + "---|" * len(tasks))
    for method in methods:
        cells = []
        for task in tasks:
            runs = [r for r in results if r.task == task and r.method == method]
            pooled = [x for r in runs for x in r.returns]
            d = _digits(pooled) if pooled else 1
            cells.append(f"{np.mean(pooled):.{d}f} +- {np.std(pooled):.{d}f} ({len(runs)})"
                         if pooled else "n/a")
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    for label, idx in (("expert", 0), ("random", 1)):
        cells = []
        for task in tasks:
            r = next(r for r in results if r.task == task)
            value = (r.expert, r.random)[idx]
            cells.append(_fmt(value, _digits([value]) if value is not None else 1))
        lines.append(f"| *{label}* | " + " | ".join(cells) + " |")
    lines += ["", "(n) = seeds. Expert: the shipped demonstrations' mean return; random: a "
              "uniform-random policy.", "",
              "## Expert-normalised score (mean over seeds)", ""]
    lines.append("| method | " + " | ".join(tasks) + " | IQM [95 % CI] |")
    lines.append("|---|" + "---|" * (len(tasks) + 1))
    n_seeds = {m: min(sum(r.task == t and r.method == m for r in results) for t in tasks)
               for m in methods}
    score_matrix = {}
    for method in methods:
        k = n_seeds[method]
        if k > 0:
            score_matrix[method] = np.array(
                [[float(r.normalise(np.mean(r.returns))) for r in
                  sorted([r for r in results if r.task == t and r.method == method],
                         key=lambda r: r.seed)[:k]] for t in tasks]).T
    finite = {m: s for m, s in score_matrix.items() if np.isfinite(s).all()}
    iqm = iqm_intervals(finite) if finite else {}
    for method in methods:
        cells = []
        for task in tasks:
            runs = [r for r in results if r.task == task and r.method == method]
            vals = [float(r.normalise(np.mean(r.returns))) for r in runs]
            cells.append(_fmt(float(np.mean(vals)), 3) if vals else "n/a")
        ci = iqm.get(method)
        cells.append(f"{ci[0]:.3f} [{ci[1]:.3f}, {ci[2]:.3f}]" if ci else "n/a")
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    lines += ["", "IQM: interquartile mean over all (task, seed) scores of a method, with a "
              "95 % stratified-bootstrap confidence interval (rliable, 2000 resamples), over "
              "the seeds every task has.", ""]
    lines += paper_section(results, tasks, methods)
    lines += ["## Sample efficiency", "",
              f"Training curve: the mean return of the episodes that ended in the last "
              f"{window} iterations (from the {window}th iteration on). Steps to first reach "
              f"{TARGET:.0%} of the expert's normalised score: median over the seeds that "
              "reached it, and how many did; AUC: the mean normalised training score over "
              "the run; n/a for a method that takes no environment steps (bc).", ""]
    lines.append("| method | " + " | ".join(f"{t} steps | {t} AUC" for t in tasks) + " |")
    lines.append("|---|" + "---|---|" * len(tasks))
    for method in methods:
        cells = []
        for task in tasks:
            runs = [r for r in results if r.task == task and r.method == method
                    and r.trains_in_env]
            if not runs:
                cells += ["n/a", "n/a"]
                continue
            hits = [h for h in (first_reach(r, window) for r in runs) if h is not None]
            cells.append(f"{int(np.median(hits)):,} ({len(hits)}/{len(runs)})" if hits
                         else f"never (0/{len(runs)})")
            cells.append(_fmt(float(np.mean([area_under_curve(r, window) for r in runs])), 3))
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    figures = plot_curves(results, tasks, methods, out, window)
    lines += ["", "## Curves", ""] + [f"![{p.stem}]({p.name})" for p in figures] + [""]
    report = out / "report.md"
    write_atomic(report, lambda tmp: tmp.write_text("\n".join(lines)))
    return report
