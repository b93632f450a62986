"""Paper-style reports of a suite's runs: ``report.md`` and one curve figure per task.

- A Table-1-style table: per task and method, mean +- std return over the pooled final
  evaluation episodes of every seed, with the expert and random anchors.
- Expert-normalised scores ``(R - R_random) / (R_expert - R_random)``, and per method the
  interquartile mean with a 95 % stratified-bootstrap confidence interval over tasks and
  seeds, computed with ``rliable``.
- Sample efficiency: the environment steps at which the training curve (mean return of
  the episodes that ended in the last 5 iterations, normalised) first reaches 0.9, as the
  median over the seeds that got there and how many did; and the area under the normalised curve
  (its mean over the run's steps, 1.0 = expert level from the first step).
- Reward curves per task: mean over seeds and a min-max band, one line per method.
"""

from __future__ import annotations

import functools
import io
import json
import math
import warnings
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bcgail.utils.atomic import write_atomic
from bcgail.errors import UserError, install_hint
from bcgail.metrics import read_metrics, steps_to_reach
from bcgail.paper import paper_normalised, paper_return
from bcgail.utils.scores import normalized_score
from bcgail.pipeline.suite import parse_run_key

TARGET = 0.9  # the normalised score that counts as "reached the expert"
# The one install hint of every message (the README says the same).
REPORT_HINT = install_hint("report")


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
    alpha: np.ndarray | None = None  # the BC weight per iteration
    disc_acc: np.ndarray | None = None  # discriminator accuracy per iteration (NaN: none)
    # the untrained Gaussian policy's return: the anchor of the paper's Random row
    random_gaussian: float | None = None
    # the code the run used (config.json's provenance): a short commit, "+dirty" when the
    # checkout had uncommitted changes, None for runs that predate provenance
    commit: str | None = None
    # the return of each evaluation during training (eval_every; NaN in the iterations
    # without one), or None for a run without them
    evals: np.ndarray | None = None
    # the expert's return with sampled actions, where the demos were recorded with mean
    # actions and carry it (``expert_return_sampled``)
    expert_sampled: float | None = None

    @property
    def trains_in_env(self) -> bool:
        """Whether the run has a training curve (BC is fitted offline and has none)."""
        return bool(len(self.steps) and self.steps.max() > 0)

    def normalise(self, x: np.ndarray | float) -> np.ndarray | float:
        """Expert-normalised value(s); NaN without anchors."""
        if self.expert is None or self.random is None or self.expert == self.random:
            return np.asarray(x, dtype=float) * np.nan
        return normalized_score(np.asarray(x, dtype=float), self.expert, self.random)


def _read_curve(path: Path) -> dict[str, np.ndarray]:
    """Per iteration: env steps, training return, episodes, alpha and the discriminator's
    accuracy (mean of its accuracies on expert and policy pairs; NaN where none)."""

    def number(row: dict[str, str], key: str, missing: float) -> float:
        return float(row[key]) if row.get(key) else missing

    cols: dict[str, list[float]] = {k: [] for k in ("steps", "curve", "episodes", "alpha",
                                                     "disc_acc", "evals")}
    for row in read_metrics(path):  # the CSV, or an archive's packed metrics.npz
        if not row.get("env_steps"):
            continue
        cols["steps"].append(int(float(row["env_steps"])))
        cols["curve"].append(number(row, "episode_return", np.nan))
        cols["episodes"].append(number(row, "episodes", 1.0))
        cols["alpha"].append(number(row, "alpha", np.nan))
        cols["disc_acc"].append((number(row, "disc_acc_expert", np.nan)
                                 + number(row, "disc_acc_policy", np.nan)) / 2)
        cols["evals"].append(number(row, "eval_return", np.nan))
    return {k: np.asarray(v) for k, v in cols.items()}


@functools.cache
def _demos_metadata(path: str) -> dict[str, Any] | None:
    """A demos file's metadata, read once per report for all the runs that share it."""
    from bcgail.data.demonstrations import read_metadata

    return read_metadata(path)


def _sampled_expert(final: dict[str, Any], config: dict[str, Any]) -> float | None:
    """The sampled-action expert's return of a run: from its ``final.json``, else from its
    demos' metadata. A run of the shipped demos reads them here, wherever it ran (the
    path it recorded is another machine's), if they are still the demos it learned from:
    their expert return is the one the run recorded (CarRacing's shipped demos changed
    expert, for one)."""
    from bcgail.shipped import shipped_demos

    if final.get("expert_return_sampled") is not None:
        return float(final["expert_return_sampled"])
    path, env = config.get("demos"), config.get("env")
    if not isinstance(path, str):
        return None
    meta = None
    if env and Path(path).parts[-3:] == ("assets", env, "demos.npz"):
        shipped = shipped_demos(env)
        meta = _demos_metadata(str(shipped)) if shipped is not None else None
        recorded = (meta or {}).get("expert_return") or {}
        if recorded.get("mean") != final.get("expert_return"):
            return None
    elif Path(path).is_file():
        meta = _demos_metadata(path)
    entry = (meta or {}).get("expert_return_sampled")
    return float(entry["mean"]) if entry else None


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
        task, method, seed = parse_run_key(key)
        if not (run / "final.json").is_file():
            missing.append(key)
            continue
        final = json.loads((run / "final.json").read_text())
        config = json.loads((run / "config.json").read_text())
        c = _read_curve(run / "metrics.csv")
        results.append(RunResult(task, method, seed, [float(r) for r in final["returns"]],
                                 final.get("expert_return"), final.get("random_return"),
                                 c["steps"], c["curve"], int(config["steps"]), c["episodes"],
                                 c["alpha"], c["disc_acc"],
                                 final.get("random_gaussian_return"),
                                 run_commit(config),
                                 c["evals"] if np.isfinite(c["evals"]).any() else None,
                                 _sampled_expert(final, config)))
    return meta, results, missing


def run_commit(config: dict[str, Any]) -> str | None:
    """The short commit a run's ``config.json`` records, ``+dirty`` when uncommitted
    changes were present; None when it records none (older runs, or no git checkout)."""
    prov = config.get("provenance") or {}
    commit = prov.get("git_commit")
    if not commit:
        return None
    return str(commit)[:7] + ("+dirty" if prov.get("git_dirty") else "")


def commits_line(results: list[RunResult]) -> str:
    """One line naming the commits the runs used, with how many runs each."""
    counts: dict[str, int] = {}
    for r in results:
        key = r.commit or "unrecorded"
        counts[key] = counts.get(key, 0) + 1
    return "Code: " + ", ".join(f"{c} ({n} run{'s' if n > 1 else ''})"
                                for c, n in sorted(counts.items())) + "."


def _runs(results: list[RunResult], task: str, method: str) -> list[RunResult]:
    """The runs of one (task, method): the one filter every table and figure uses."""
    return [r for r in results if r.task == task and r.method == method]


def _share_anchors(results: list[RunResult]) -> None:
    """Runs without demonstrations (an RL baseline) take their task's anchors."""
    anchors: dict[str, tuple[float, float, float | None, float | None]] = {}
    for r in results:
        if r.expert is not None and r.random is not None:
            anchors.setdefault(r.task, (r.expert, r.random, r.random_gaussian,
                                        r.expert_sampled))
    for r in results:
        if (r.expert is None or r.random is None) and r.task in anchors:
            r.expert, r.random, r.random_gaussian, r.expert_sampled = anchors[r.task]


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
    unfinished_keys = {k: parse_run_key(k)[:2] for k in missing}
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
    return steps_to_reach(r.steps, r.normalise(smooth(r.curve, window, r.episodes)), TARGET)


def reach_level(r: RunResult, level: float, window: int) -> int | None:
    """Env steps at which the smoothed raw training curve first reaches ``level``."""
    return steps_to_reach(r.steps, smooth(r.curve, window, r.episodes), level)


# The expert-normalised level below which "reaching the reference's final score" is
# flagged as only leaving the random policy.
NEAR_RANDOM = 0.1


def gail_reference_section(results: list[RunResult], tasks: list[str], methods: list[str],
                           window: int, reference: str = "gail") -> list[str]:
    """Per task, the env steps each method's training curve needs to reach the reference
    method's final score (the mean of its seeds' final evaluations), and how many times
    fewer than the reference's own: the paper's "N x more sample efficient than GAIL".
    Nothing when no task has the reference method."""
    levels = {t: float(np.mean([np.mean(r.returns) for r in _runs(results, t, reference)]))
              for t in tasks if _runs(results, t, reference)}
    if not levels:
        return []
    shown = [t for t in tasks if t in levels]
    lines = ["", f"## Steps to reach {reference}'s final score", "",
             f"The level: the mean of {reference}'s final evaluations over its seeds. Steps: "
             "the median over seeds of the env steps at which the smoothed training curve "
             "first reaches it (seeds that did / all), and the ratio of "
             f"{reference}'s median steps to the method's (x: how many times fewer steps); "
             "never = no seed reached it within its budget; n/a: a method without env "
             "steps.", "",
             "| method | " + " | ".join(f"{t} (level {_fmt(levels[t])})" for t in shown) + " |",
             "|---|" + "---|" * len(shown)]

    def median_steps(task: str, method: str) -> tuple[int | None, int, int]:
        runs = [r for r in _runs(results, task, method) if r.trains_in_env]
        hits = [h for h in (reach_level(r, levels[task], window) for r in runs)
                if h is not None]
        return (int(np.median(hits)) if hits else None), len(hits), len(runs)

    for method in methods:
        cells = []
        for task in shown:
            steps, hit, n = median_steps(task, method)
            if n == 0:
                cells.append("n/a")
                continue
            if steps is None:
                cells.append(f"never (0/{n})")
                continue
            ref = median_steps(task, reference)[0]
            ratio = f", {ref / steps:.1f}x" if ref is not None and steps > 0 else ""
            cells.append(f"{steps:,} ({hit}/{n}){ratio}")
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    # A level next to the random policy's is reached by leaving it at all, which says
    # nothing about the paper's claim: say so under the table rather than let a ratio
    # stand for sample efficiency.
    near_random = []
    for task in shown:
        ref = _runs(results, task, reference)[0]
        score = float(ref.normalise(levels[task]))
        if math.isfinite(score) and score < NEAR_RANDOM:
            near_random.append(f"{task} ({_fmt(score, 2)})")
    if near_random:
        lines += ["", f"Not a test of sample efficiency where {reference}'s final score is "
                  f"within {NEAR_RANDOM:.0%} of the random policy's (expert-normalised: "
                  f"{', '.join(near_random)}): there the steps measure only how soon a "
                  "method leaves the random policy's level."]
    return lines + [""]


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
        raise UserError(f"reports need rliable: {REPORT_HINT}") from None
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


def _seeds(n: int) -> str:
    """``1 seed``, ``3 seeds``: a legend's count."""
    return f"{n} seed{'' if n == 1 else 's'}"


def _fmt(x: float | None, digits: int = 1) -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else \
        f"{x:.{digits}f}"


def _digits(values: list[float]) -> int:
    scale = max((abs(v) for v in values if math.isfinite(v)), default=1.0)
    return 3 if scale < 2 else (2 if scale < 20 else 1)


# One colour per method name, the same in every report. bc-gail, the paper's method, gets
# the strongest colour (and a thicker line); red is RED's, so no other method is red.
METHOD_COLOURS = {"bc-gail": "#0033cc", "gail": "#2ca02c", "red": "#d62728",
                  "sail": "#ff7f0e", "bc": "#555555", "bc-pretrain-gail": "#9467bd",
                  "ppo": "#8c564b", "reinforce": "#e377c2"}
# Other labels (a suite's own, e.g. an ablation's) draw from these, chosen by a stable
# hash of the name, so a label keeps its colour from one report to the next.
SPARE_COLOURS = ["#17becf", "#bcbd22", "#7f7f7f", "#1f77b4", "#ff9896", "#98df8a",
                 "#c49c94", "#f7b6d2", "#dbdb8d", "#9edae5", "#c5b0d5", "#ffbb78"]
DPI = 200  # PNG resolution; the SVG beside it scales without one


def method_colour(method: str) -> str:
    """The fixed colour of a method label."""
    if method in METHOD_COLOURS:
        return METHOD_COLOURS[method]
    return SPARE_COLOURS[zlib.crc32(method.encode()) % len(SPARE_COLOURS)]


def _line_width(method: str) -> float:
    return 2.2 if method == "bc-gail" else 1.3


def _pyplot() -> Any:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise UserError(f"reports need matplotlib: {REPORT_HINT}") from None
    return plt


def steps_label(x: float, _pos: Any = None) -> str:
    """Axis label of an env step count: 0, 500, 100k, 1.5M."""
    if abs(x) >= 1e6:
        return f"{x / 1e6:.3g}M"
    if abs(x) >= 1e3:
        return f"{x / 1e3:.3g}k"
    return f"{x:.0f}"


#: A task whose longest run is more than this many times its shortest gets a log steps
#: axis: on a linear one the short runs would be squeezed into its first few percent.
LOG_AXIS_RATIO = 4.0


def steps_scale(lengths: Sequence[float]) -> str:
    """``"log"`` when the runs' lengths in env steps differ by more than
    :data:`LOG_AXIS_RATIO` (the grid world's REINFORCE at 15x the imitation methods'
    budget), else ``"linear"``."""
    positive = [x for x in lengths if x > 0]
    if not positive or max(positive) <= LOG_AXIS_RATIO * min(positive):
        return "linear"
    return "log"


def _steps_axis(ax: Any, scale: str = "linear") -> None:
    from matplotlib.ticker import FuncFormatter, NullFormatter

    ax.set_xscale(scale)
    ax.xaxis.set_major_formatter(FuncFormatter(steps_label))
    if scale == "log":
        ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("environment steps" + (" (log scale)" if scale == "log" else ""))


def _save(fig: Any, path: Path, svg: bool = False) -> Path:
    """``path`` (PNG at :data:`DPI`) and, with ``svg``, the same figure as SVG beside it
    (a vector copy on request: it doubles a report's size)."""
    # bbox_inches="tight" keeps the legend, which sits outside the axes.
    png = io.BytesIO()
    fig.savefig(png, dpi=DPI, format="png", bbox_inches="tight")
    data = opaque_png(png.getvalue())
    write_atomic(path, lambda tmp: tmp.write_bytes(data))
    if svg:
        write_atomic(path.with_suffix(".svg"), lambda tmp: fig.savefig(
            tmp, dpi=DPI, format="svg", bbox_inches="tight"))
    return path


def opaque_png(data: bytes) -> bytes:
    """A PNG without its alpha channel where every pixel is opaque (matplotlib's always
    are, on a white figure), recompressed: the same pixels in a tenth less space."""
    from PIL import Image

    image = Image.open(io.BytesIO(data))
    if image.mode == "RGBA" and image.getextrema()[3] == (255, 255):
        image = image.convert("RGB")
    out = io.BytesIO()
    image.save(out, format="PNG", optimize=True)
    return out.getvalue()


def _legend_outside(ax: Any) -> None:
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)


def _stack(runs: list[RunResult], values: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Steps and a (seeds, iterations) array cut to the shortest run."""
    n = min(len(v) for v in values)
    return runs[0].steps[:n], np.stack([v[:n] for v in values])


def _band_text(per_seed: bool) -> str:
    return ("thin lines: each seed; thick: their mean" if per_seed
            else "line: mean over seeds; band: min to max over the seeds")


def plot_curves(results: list[RunResult], tasks: list[str], methods: list[str], out: Path,
                window: int, per_seed: bool = False, svg: bool = False) -> list[Path]:
    """One figure per task (PNG, and SVG with ``svg``): mean training return over seeds
    with a min-max band, or every seed's curve with ``per_seed``; a method that takes no
    env steps (bc) is a level line at its final evaluation return."""
    plt = _pyplot()
    paths = []
    for task in tasks:
        fig, ax = plt.subplots(figsize=(6.4, 4))
        anchors = None
        scale = steps_scale([r.steps[-1] for m in methods for r in _runs(results, task, m)
                             if r.trains_in_env and len(r.steps)])
        for method in methods:
            runs = _runs(results, task, method)
            if not runs:
                continue
            anchors = anchors or (runs[0].expert, runs[0].random)
            colour, width = method_colour(method), _line_width(method)
            if not any(r.trains_in_env for r in runs):
                # Fitted offline (bc): its final evaluation, as a level to compare with.
                ax.axhline(float(np.mean([x for r in runs for x in r.returns])),
                           color=colour, linestyle="-.", linewidth=width,
                           label=f"{method} (offline; final evaluation, {_seeds(len(runs))})")
                continue
            steps, curves = _stack(runs, [smooth(r.curve, window, r.episodes) for r in runs])
            with warnings.catch_warnings():
                # Iterations before any episode ended are NaN in every seed.
                warnings.simplefilter("ignore", RuntimeWarning)
                mean = np.nanmean(curves, axis=0)
                low, high = np.nanmin(curves, axis=0), np.nanmax(curves, axis=0)
            # A run of very few iterations leaves one smoothed point: mark the points, or
            # the line would not show at all.
            marker = "o" if np.isfinite(mean).sum() < 3 else None
            ax.plot(steps, mean, color=colour, linewidth=width, marker=marker,
                    label=f"{method} ({_seeds(len(runs))})", zorder=3 if method == "bc-gail" else 2)
            if per_seed:
                for curve in curves:
                    ax.plot(steps, curve, color=colour, linewidth=0.7, alpha=0.45)
            else:
                ax.fill_between(steps, low, high, color=colour, alpha=0.15, linewidth=0)
        if anchors and anchors[0] is not None:
            ax.axhline(anchors[0], color="k", linestyle="--", linewidth=1, label="expert")
            ax.axhline(anchors[1], color="grey", linestyle=":", linewidth=1, label="random")
        _steps_axis(ax, scale)
        ax.set_ylabel(f"training episode return\n(episodes of the last {window} iterations)")
        ax.set_title(f"{task}\n{_band_text(per_seed)}", fontsize=9)
        _legend_outside(ax)
        paths.append(_save(fig, out / f"curves-{task}.png", svg))
        plt.close(fig)
    return paths


def plot_evaluations(results: list[RunResult], tasks: list[str], methods: list[str],
                     out: Path, svg: bool = False) -> list[Path]:
    """One figure per task whose runs evaluated during training (``eval_every``): the
    evaluation return against env steps, mean over seeds with a min-max band; none for
    tasks without such runs."""
    plt = _pyplot()
    paths = []
    for task in tasks:
        present = [(m, [r for r in _runs(results, task, m) if r.evals is not None])
                   for m in methods]
        present = [(m, runs) for m, runs in present if runs]
        if not present:
            continue
        fig, ax = plt.subplots(figsize=(6.4, 4))
        anchors = None
        for method, runs in present:
            anchors = anchors or (runs[0].expert, runs[0].random)
            steps, values = _stack(runs, [r.evals for r in runs])  # type: ignore[misc]
            keep = np.isfinite(values).all(axis=0)
            colour = method_colour(method)
            ax.plot(steps[keep], values[:, keep].mean(axis=0), color=colour, marker="o",
                    markersize=3, linewidth=_line_width(method),
                    label=f"{method} ({_seeds(len(runs))})")
            ax.fill_between(steps[keep], values[:, keep].min(axis=0),
                            values[:, keep].max(axis=0), color=colour, alpha=0.15,
                            linewidth=0)
        if anchors and anchors[0] is not None:
            ax.axhline(anchors[0], color="k", linestyle="--", linewidth=1, label="expert")
            ax.axhline(anchors[1], color="grey", linestyle=":", linewidth=1, label="random")
        _steps_axis(ax)
        ax.set_ylabel("evaluation return\n(fixed-seed episodes during training)")
        ax.set_title(f"{task}\n{_band_text(False)}", fontsize=9)
        _legend_outside(ax)
        paths.append(_save(fig, out / f"eval-{task}.png", svg))
        plt.close(fig)
    return paths


def plot_signals(results: list[RunResult], tasks: list[str], methods: list[str], out: Path,
                 svg: bool = False) -> list[Path]:
    """One figure per task: alpha (the BC weight) and the discriminator's accuracy (mean
    of its accuracies on expert and policy pairs) over training, mean over seeds with a
    min-max band. Methods without a BC term or a discriminator are left out of a panel."""
    plt = _pyplot()
    paths = []
    for task in tasks:
        fig, axes = plt.subplots(1, 2, figsize=(9.6, 3.6))
        drawn = False
        for method in methods:
            runs = [r for r in _runs(results, task, method) if r.trains_in_env]
            for ax, key in zip(axes, ("alpha", "disc_acc")):
                values = [getattr(r, key) for r in runs]
                if not values or any(v is None for v in values):
                    continue
                steps, arr = _stack(runs, values)
                if key == "alpha" and not np.nanmax(arr, initial=0.0) > 0:
                    continue  # no BC term (alpha 0 throughout)
                if not np.isfinite(arr).any():
                    continue  # no discriminator
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)
                    mean = np.nanmean(arr, axis=0)
                    low, high = np.nanmin(arr, axis=0), np.nanmax(arr, axis=0)
                colour = method_colour(method)
                ax.plot(steps, mean, color=colour, linewidth=_line_width(method),
                        label=f"{method} ({_seeds(len(runs))})")
                ax.fill_between(steps, low, high, color=colour, alpha=0.15, linewidth=0)
                drawn = True
        if not drawn:
            plt.close(fig)
            continue
        axes[0].set_ylabel("alpha (weight of the BC term)")
        axes[0].set_ylim(-0.02, 1.02)
        axes[1].set_ylabel("discriminator accuracy\n(mean on expert and policy pairs)")
        axes[1].axhline(0.5, color="grey", linestyle=":", linewidth=1)
        for ax in axes:
            _steps_axis(ax)
        axes[0].set_title("alpha", fontsize=9)
        axes[1].set_title("discriminator accuracy (0.5: cannot tell them apart)", fontsize=9)
        fig.suptitle(f"{task}: {_band_text(False)}", fontsize=9)
        handles: dict[str, Any] = {}
        for ax in axes:
            for h, label in zip(*ax.get_legend_handles_labels()):
                handles.setdefault(label, h)
        axes[1].legend(handles.values(), handles.keys(), fontsize=7, loc="upper left",
                       bbox_to_anchor=(1.01, 1.0), frameon=False)
        fig.tight_layout()
        paths.append(_save(fig, out / f"training-{task}.png", svg))
        plt.close(fig)
    return paths


def plot_profiles(scores: dict[str, np.ndarray], out: Path, reps: int = 2000, seed: int = 0,
                  svg: bool = False) -> Path | None:
    """rliable's performance profiles: per method, the fraction of (task, seed) runs whose
    final normalised score exceeds tau, with 95 % stratified-bootstrap bands. None for
    fewer than two runs in all."""
    if not scores or sum(s.size for s in scores.values()) < 2:
        return None
    try:
        from rliable import library as rly
        from rliable import plot_utils
    except ImportError:
        raise UserError(f"reports need rliable: {REPORT_HINT}") from None
    plt = _pyplot()
    values = np.concatenate([s.ravel() for s in scores.values()])
    taus = np.linspace(min(0.0, float(values.min())), max(1.1, float(values.max())), 101)
    saved = np.random.get_state()  # seeded as in iqm_intervals: the same file every time
    np.random.seed(seed)
    try:
        profiles, cis = rly.create_performance_profile(scores, taus, reps=reps)
    finally:
        np.random.set_state(saved)
    fig, ax = plt.subplots(figsize=(6.4, 4))
    plot_utils.plot_performance_profiles(
        profiles, taus, performance_profile_cis=cis, ax=ax,
        colors={m: method_colour(m) for m in scores},
        xlabel=r"expert-normalised score $\tau$",
        ylabel=r"fraction of runs with score $> \tau$")
    for line in ax.get_lines():
        line.set_label(line.get_label())
    ax.legend([plt.Line2D([], [], color=method_colour(m), linewidth=_line_width(m))
               for m in scores], list(scores), fontsize=7, loc="upper left",
              bbox_to_anchor=(1.01, 1.0), frameon=False)
    ax.set_title("performance profiles over all tasks and seeds\n(band: 95 % stratified "
                 "bootstrap CI)", fontsize=9)
    path = _save(fig, out / "profiles.png", svg)
    plt.close(fig)
    return path


def _gaussian_normalised(r: RunResult, sampled_expert: bool = False) -> float:
    """The run's final mean return normalised with the untrained-policy anchor (the
    paper's Random row), or with the uniform one when its demos predate that anchor;
    ``sampled_expert``: against the expert's sampled-action return (NaN without it)."""
    random = r.random_gaussian if r.random_gaussian is not None else r.random
    expert = r.expert_sampled if sampled_expert else r.expert
    if expert is None or random is None or expert == random:
        return math.nan
    return float(normalized_score(float(np.mean(r.returns)), expert, random))


def paper_section(results: list[RunResult], tasks: list[str], methods: list[str]
                  ) -> list[str]:
    """Our normalised scores beside the paper's Table 1, for the tasks and methods the paper
    has; else nothing. Both sides use one definition of random: the paper's Random row is
    the untrained Gaussian policy, so ours is normalised with our untrained-policy anchor
    where the demos carry it (marked * where they do not and the uniform one is used)."""
    pairs = [(t, m) for t in tasks for m in methods if paper_normalised(t, m) is not None]
    if not pairs:
        return []
    shown = [t for t in tasks if any(p[0] == t for p in pairs)]
    head = ["| method | " + " | ".join(shown) + " |", "|---|" + "---|" * len(shown)]

    def rows(paper: Callable[[str, str], float | None],
             cell: Callable[[str, str], str]) -> list[str]:
        """One row per method the paper has on some shown task: ``cell(task, method)``."""
        return [f"| {m} | " + " | ".join(cell(t, m) for t in shown) + " |" for m in methods
                if any(paper(t, m) is not None for t in shown)]

    def normalised_cell(task: str, method: str, sampled_expert: bool = False) -> str:
        runs = _runs(results, task, method)
        ours = np.mean([_gaussian_normalised(r, sampled_expert) for r in runs]) if runs \
            else math.nan
        uniform = any(r.random_gaussian is None for r in runs)
        return (f"{_fmt(float(ours), 2)}{'*' if uniform else ''} / "
                f"{_fmt(paper_normalised(task, method), 2)}")

    def raw_cell(task: str, method: str) -> str:
        pooled = [x for r in _runs(results, task, method) for x in r.returns]
        return (f"{_fmt(float(np.mean(pooled))) if pooled else 'n/a'} / "
                f"{_fmt(paper_return(task, method))}")

    sampled = all(r.expert_sampled is not None for r in results if r.task in shown)
    lines = ["## Beside the paper (expert-normalised: ours / the paper's table)", ""]
    if sampled:
        lines += ["Against the expert's return with sampled actions (the headline): the "
                  "paper's expert row is the return of its demonstrations, which the authors "
                  "most likely recorded with sampled actions, and both sides score imitators "
                  "with sampled actions, so this scores expert and imitators alike. Ours were "
                  "recorded with mean actions; their sampled-action return is in their "
                  "metadata.", "", *head,
                  *rows(paper_normalised, lambda t, m: normalised_cell(t, m, True)), "",
                  "Against the expert's mean-action return (the demos' own return):", ""]
    lines += [*head, *rows(paper_normalised, normalised_cell)]
    lines += ["", "Random = the untrained Gaussian policy (std 1, unclipped actions) on both "
              "sides, as the paper's Random row; * = our demos lack that anchor, so the "
              "uniform-random one is used.", "",
              "Raw mean returns (ours / the paper's; the experts and random policies differ, "
              "so compare the normalised scores above):", "", *head,
             *rows(paper_return, raw_cell)]
    labels = [("expert (mean actions)", "Expert", "expert"),
              ("random (untrained policy)", "Random", "random_gaussian")]
    if sampled:
        labels.insert(1, ("expert (sampled actions)", "Expert", "expert_sampled"))
    for label, row, field in labels:
        cells = []
        for task in shown:
            r = next(r for r in results if r.task == task)
            cells.append(f"{_fmt(getattr(r, field))} / {_fmt(paper_return(task, row))}")
        lines.append(f"| *{label}* | " + " | ".join(cells) + " |")
    lines += ["", "The paper's experts are stronger than ours on most tasks, and its budgets "
              "are 1M (Hopper, Car Racing), 2M (Reacher) and 3M steps; a suite with smaller "
              "budgets compares learning speed more than final scores.", ""]
    return lines


def write_report(roots: Path | Sequence[Path], out: Path | None = None, window: int = 5,
                 tasks: Sequence[str] | None = None, methods: Sequence[str] | None = None,
                 per_seed: bool = False, svg: bool = False) -> Path:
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
             "", commits_line(results),
             "", "## Final return (mean +- std over the pooled evaluation episodes)", ""]
    lines.append("| method | " + " | ".join(tasks) + " |")
    lines.append("|---|" + "---|" * len(tasks))
    for method in methods:
        cells = []
        for task in tasks:
            runs = _runs(results, task, method)
            pooled = [x for r in runs for x in r.returns]
            d = _digits(pooled) if pooled else 1
            cells.append(f"{np.mean(pooled):.{d}f} +- {np.std(pooled):.{d}f} ({len(runs)})"
                         if pooled else "n/a")
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    for label, idx in (("expert", 0), ("random", 1), ("random (untrained policy)", 2)):
        cells = []
        for task in tasks:
            r = next(r for r in results if r.task == task)
            value = (r.expert, r.random, r.random_gaussian)[idx]
            cells.append(_fmt(value, _digits([value]) if value is not None else 1))
        lines.append(f"| *{label}* | " + " | ".join(cells) + " |")
    lines += ["", "(n) = seeds. Expert: the shipped demonstrations' mean return; random: a "
              "uniform-random policy (the anchor of our normalised scores); random "
              "(untrained policy): the freshly initialised policy (Gaussian with std 1 and "
              "unclipped actions on continuous actions, near-uniform on discrete ones; the "
              "paper's Random row, the anchor of the comparison with Table 1).", "",
              "## Expert-normalised score (mean over seeds [range])", ""]
    lines.append("| method | " + " | ".join(tasks) + " | IQM [95 % CI] |")
    lines.append("|---|" + "---|" * (len(tasks) + 1))
    n_seeds = {m: min(len(_runs(results, t, m)) for t in tasks)
               for m in methods}
    score_matrix = {}
    for method in methods:
        k = n_seeds[method]
        if k > 0:
            score_matrix[method] = np.array(
                [[float(r.normalise(np.mean(r.returns))) for r in
                  sorted(_runs(results, t, method),
                         key=lambda r: r.seed)[:k]] for t in tasks]).T
    finite = {m: s for m, s in score_matrix.items() if np.isfinite(s).all()}
    iqm = iqm_intervals(finite) if finite else {}
    for method in methods:
        cells = []
        for task in tasks:
            runs = _runs(results, task, method)
            vals = [float(r.normalise(np.mean(r.returns))) for r in runs]
            if not vals:
                cells.append("n/a")
            elif len(vals) == 1:
                cells.append(_fmt(vals[0], 3))
            else:
                cells.append(f"{_fmt(float(np.mean(vals)), 3)} [{_fmt(min(vals), 2)}, "
                             f"{_fmt(max(vals), 2)}]")
        ci = iqm.get(method)
        cells.append(f"{ci[0]:.3f} [{ci[1]:.3f}, {ci[2]:.3f}]" if ci else "n/a")
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    lines += ["", "Per task: the mean over seeds and, in brackets, the range (min, max) of "
              "the seeds' scores: with 3 seeds a range, not a confidence interval. IQM: "
              "interquartile mean over all (task, seed) scores of a method, with a 95 % "
              "stratified-bootstrap confidence interval (rliable, 2000 resamples), over the "
              "seeds every task has.", ""]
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
            runs = [r for r in _runs(results, task, method) if r.trains_in_env]
            if not runs:
                cells += ["n/a", "n/a"]
                continue
            hits = [h for h in (first_reach(r, window) for r in runs) if h is not None]
            cells.append(f"{int(np.median(hits)):,} ({len(hits)}/{len(runs)})" if hits
                         else f"never (0/{len(runs)})")
            cells.append(_fmt(float(np.mean([area_under_curve(r, window) for r in runs])), 3))
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    lines += gail_reference_section(results, tasks, methods, window)
    figures = plot_curves(results, tasks, methods, out, window, per_seed, svg)
    lines += ["", "## Curves", "",
              f"Training return per task ({_band_text(per_seed)}; the legend gives each "
              "method's number of seeds)."
              + (" Each figure is also an SVG of the same name." if svg else ""), ""]
    lines += [f"![{p.stem}]({p.name})" for p in figures] + [""]
    evaluations = plot_evaluations(results, tasks, methods, out, svg)
    if evaluations:
        lines += ["## Evaluation during training", "",
                  "The return of the evaluations during training (`eval_every`: the same "
                  f"seeds each time) against env steps; {_band_text(False)}.", ""]
        lines += [f"![{p.stem}]({p.name})" for p in evaluations] + [""]
    signals = plot_signals(results, tasks, methods, out, svg)
    if signals:
        lines += ["## Alpha and discriminator accuracy", "",
                  "The BC weight alpha and the discriminator's accuracy (mean of its "
                  "accuracies on expert and on policy pairs) per iteration; "
                  f"{_band_text(False)}.", ""]
        lines += [f"![{p.stem}]({p.name})" for p in signals] + [""]
    profile = plot_profiles(finite, out, svg=svg)
    if profile is not None:
        lines += ["## Performance profiles", "",
                  "The fraction of a method's (task, seed) runs whose final expert-normalised "
                  "score exceeds tau (rliable; 95 % stratified-bootstrap band), over the seeds "
                  "every task has.", "", f"![{profile.stem}]({profile.name})", ""]
    report = out / "report.md"
    write_atomic(report, lambda tmp: tmp.write_text("\n".join(lines)))
    return report
