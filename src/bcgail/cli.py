"""The ``bcgail`` command line. The only module that prints for people."""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
from collections.abc import Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any, NoReturn

from bcgail.algos.registry import METHODS
from bcgail.config import CARRACING_DEFAULTS, CNNS, CRITICS, ENCODERS, LEARNERS, TrainConfig
from bcgail.errors import NumericalError, UserError
from bcgail.experts.dagger_settings import DaggerSettings
from bcgail.utils.atomic import can_create


# A help text's "{grid:FIELD}" becomes "; Key-Door: VALUE" where the grid world's default
# differs from the MuJoCo one, so that --help shows what will run on either.
_GRID_MARK = re.compile(r"\{grid:(\w+)\}")


def _grid_note(match: re.Match[str]) -> str:
    from bcgail.config import env_defaults  # imports the envs: only when help is shown

    name = match.group(1)
    grid = env_defaults("KeyDoor-8x8-v0")
    if name not in grid or grid[name] == getattr(TrainConfig(), name):
        return ""
    value = "none" if grid[name] is None else grid[name]
    return f"; Key-Door: {value:,}" if isinstance(value, int) and value >= 10_000 \
        else f"; Key-Door: {value}"


def _shown(name: str) -> str:
    """``(DEFAULT{grid:name})`` for a help text: the MuJoCo default and, filled in when
    help is printed, the Key-Door grid's own."""
    value = getattr(TrainConfig(), name)
    return f"({'none' if value is None else value}{{grid:{name}}})"


class _Parser(argparse.ArgumentParser):
    """argparse that reports bad usage as one ``error:`` line and exit status 2."""

    def error(self, message: str) -> NoReturn:
        sys.stderr.write(f"error: {message}; see `{self.prog} --help`\n")
        raise SystemExit(2)

    def format_help(self) -> str:
        """The help, with each "{grid:FIELD}" mark filled in (see :func:`_grid_note`)."""
        for action in self._actions:
            if action.help and "{grid:" in action.help:
                action.help = _GRID_MARK.sub(_grid_note, action.help)
        return super().format_help()


def _int(text: str) -> int:
    try:
        return int(float(text)) if "e" in text.lower() else int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


def _names(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"{text!r} names nothing; give comma-separated names")
    return names


def _sizes(text: str) -> tuple[int, ...]:
    try:
        sizes = tuple(int(n) for n in _names(text))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not comma-separated layer sizes, "
                                         "e.g. 256,256") from None
    return sizes


class _KwargsAction(argparse.Action):
    """``--env-kwargs KEY=VALUE`` (repeatable) into one dict; VALUE as JSON if it parses."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> None:
        key, sep, text = str(values).partition("=")
        if not sep or not key.strip():
            parser.error(f"{option_string} {values!r}: write KEY=VALUE, e.g. "
                         f"{option_string} ctrl_cost_weight=0.1")
        try:
            value = json.loads(text)
        except json.JSONDecodeError:
            value = text
        kwargs = dict(getattr(namespace, self.dest, None) or {})
        kwargs[key.strip()] = value
        setattr(namespace, self.dest, kwargs)


def _seeds(text: str) -> list[int]:
    try:
        return [int(n) for n in _names(text)]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of "
                                         "integer seeds, e.g. 0,1") from None


def _add_learner_options(p: argparse.ArgumentParser) -> None:
    d = TrainConfig()
    g = p.add_argument_group(
        "learner (defaults: the paper's PPO settings for MuJoCo; the Key-Door grid world "
        "has its own, listed in docs/envs/keydoor.md)")
    g.add_argument("--learner", default=None, choices=LEARNERS,
                   help="policy-gradient learner; a2c and reinforce take one pass per rollout "
                        "and reinforce uses Monte-Carlo returns (ppo{grid:learner})")
    g.add_argument("--n-envs", type=_int, default=None, help=f"parallel envs {_shown('n_envs')}")
    g.add_argument("--env-workers", type=_int, default=d.env_workers,
                   help="worker processes that step blocks of envs while this process "
                        "steps one too (0: none; 1 suits two cores); a pure speed setting, "
                        "results are identical (%(default)s)")
    g.add_argument("--threads", type=_int, default=d.threads,
                   help="torch threads for this run: 1 for MuJoCo or when runs share the "
                        "machine; one per core speeds up a lone grid-world or pixel run "
                        "(%(default)s)")
    g.add_argument("--n-steps", type=_int, default=None,
                   help=f"steps per env per iteration {_shown('n_steps')}")
    g.add_argument("--epochs", type=_int, default=None, help=f"PPO epochs {_shown('epochs')}")
    g.add_argument("--minibatches", type=_int, default=None,
                   help=f"minibatches per epoch {_shown('minibatches')}")
    g.add_argument("--lr", type=_float, default=None,
                   help=f"Adam learning rate, decayed linearly to 0 {_shown('lr')}")
    g.add_argument("--lr-horizon", type=_int, default=None,
                   help="env steps over which the learning rate decays to 0, at least "
                        "--steps (default: --steps); a run with --steps S --lr-horizon H is "
                        "the first S steps of the run with --steps H")
    g.add_argument("--entropy-coef", type=_float, default=None,
                   help=f"entropy bonus {_shown('entropy_coef')}")
    g.add_argument("--shared-trunk", action="store_true",
                   help="one trunk for actor and critic instead of two separate nets")
    g.add_argument("--encoder", default=None, choices=ENCODERS,
                   help="mlp: MLPs on the (one-hot) observation; conv: an 8-channel, "
                        "2-layer 3x3 convolution over a grid of object ids before the "
                        "policy, value and critic; ego (Key-Door): the convolution over the "
                        "grid re-centred on the agent; ego-mlp (Key-Door): MLPs over that "
                        "re-centred grid, their first layer a lookup table, about 17x "
                        "faster than ego (mlp; Key-Door: ego-mlp)")
    g.add_argument("--cnn", default=None, choices=CNNS,
                   help="CNN size for image observations (CarRacingFast-v0 only): small "
                        "(the default there) or authors (their Nature-style policy CNN "
                        "and 4-conv discriminator, about 20x slower to train)")
    g.add_argument("--eval-episodes", type=_int, default=d.eval_episodes,
                   help="episodes of the final evaluation (%(default)s)")
    g.add_argument("--eval-deterministic", action="store_true",
                   help="evaluate with mean actions (default: sampled, as in the paper)")
    g.add_argument("--no-tensorboard", action="store_true", help="skip TensorBoard events")
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    g.add_argument("--env-kwargs", action=_KwargsAction, default=None, metavar="KEY=VALUE",
                   help="a keyword argument for gym.make (repeatable); VALUE is read as JSON "
                        "where it parses (0.1, true, [1, 2]) and as a string otherwise")
    g.add_argument("--policy-hidden", type=_sizes, default=None, metavar="N,N",
                   help="hidden layer sizes of the policy's and the value's MLPs "
                        "(64,64)")
    g.add_argument("--policy-activation", default=None, choices=["tanh", "relu"],
                   help="their activation (tanh)")
    g.add_argument("--device", default=None, metavar="DEVICE",
                   help="auto, cpu, cuda or cuda:K: where the nets and their batches train; "
                        "the envs step on the CPU (cpu)")
    g = p.add_argument_group("evaluation during training (off by default)")
    g.add_argument("--eval-every", type=_int, default=None, metavar="N",
                   help="evaluate every N iterations (and after the last) on fixed seeds; "
                        "the curve goes to metrics.csv and TensorBoard, the best policy to "
                        "policy_best.pt (0: never)")
    g.add_argument("--eval-episodes-during", type=_int, default=None, metavar="M",
                   help="episodes of each of those evaluations (5)")
    g.add_argument("--video-every", type=_int, default=None, metavar="N",
                   help="a GIF of one episode every N iterations, in RUN/videos (0: never)")


class _PrintAndExitAction(argparse.Action):
    """A flag with no value that prints something and exits, like ``--help``."""

    def __init__(self, option_strings: list[str], dest: str = argparse.SUPPRESS,
                 default: str = argparse.SUPPRESS, help: str | None = None) -> None:
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)


class _VersionAction(_PrintAndExitAction):
    """``--version``: computed only when asked (it may run git)."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> None:
        from bcgail.overrides import version_line

        print(version_line())
        parser.exit()


def _add_run_options(p: argparse.ArgumentParser) -> None:
    """--set, --config and --log-every, shared by ``train`` and ``expert train``."""
    g = p.add_argument_group("any setting, and reruns")
    g.add_argument("--set", action="append", default=None, metavar="KEY=VALUE",
                   help="set any field of config.json, e.g. --set gamma=0.98 --set "
                        "disc_lr=1e-4 (repeatable; none for an optional one; wins over the "
                        "flags); the fields: see `bcgail train --help-settings`")
    g.add_argument("--help-settings", action=_SettingsHelpAction,
                   help="list every KEY that --set takes, with its type, and exit")
    g.add_argument("--config", default=None, metavar="FILE",
                   help="rerun a saved config.json (or a run directory's): its settings, "
                        "then any flags and --set given here")
    g.add_argument("--log-every", type=_int, default=1, metavar="N",
                   help="when stderr is not a terminal (nohup, Slurm, a pipe): one plain "
                        "line every N iterations or BC epochs instead of a bar (%(default)s)")


class _SettingsHelpAction(_PrintAndExitAction):
    """``--help-settings``: every TrainConfig field, with its type and default."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> None:
        from bcgail.overrides import settable_fields

        print("--set KEY=VALUE takes these keys (type; MuJoCo default):")
        for line in settable_fields():
            print(f"  {line}")
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    """The full ``bcgail`` argument parser."""
    parser = _Parser(prog="bcgail", description=(
        "Sample-efficient imitation learning: GAIL augmented with an annealed BC term "
        "(Jena, Liu, Sycara, CoRL 2020), its baselines, experts and demonstrations."))
    parser.add_argument("--version", action=_VersionAction,
                        help="print the version (and git commit of a checkout) and exit")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    expert = sub.add_parser("expert", help="train experts").add_subparsers(
        dest="action", required=True, parser_class=_Parser)
    et = expert.add_parser("train", help="train a PPO expert on the environment reward")
    et.add_argument("--env", required=True, help="gymnasium id, e.g. Hopper-v5")
    et.add_argument("--steps", type=_int, required=True, help="environment steps")
    et.add_argument("--seed", type=_int, default=0, help="random seed (%(default)s)")
    et.add_argument("--out", required=True, help="new directory for the expert")
    _add_learner_options(et)
    _add_run_options(et)
    ed = expert.add_parser("distil", help="distil the CarRacingFast-v0 pursuit driver into a "
                                          "CNN policy on the frames (DAgger)")
    ed.add_argument("--out", required=True, help="new directory for the expert")
    dd = DaggerSettings()
    for name, text in (("rounds", "DAgger rounds"), ("envs", "envs driven per round"),
                       ("steps", "steps per env and round"),
                       ("epochs", "BC epochs over all labelled states, each round"),
                       ("eval-episodes", "mean-action episodes of the final evaluation")):
        field = {"envs": "n_envs"}.get(name, name.replace("-", "_"))
        ed.add_argument(f"--{name}", type=_int, default=getattr(dd, field), dest=field,
                        help=f"{text} (%(default)s)")
    ed.add_argument("--beta-decay", type=float, default=dd.beta_decay,
                    help="round k executes the driver's action with probability "
                         "beta_decay**k (%(default)s)")
    ed.add_argument("--seed", type=_int, default=dd.seed, help="random seed (%(default)s)")
    ed.add_argument("--threads", type=_int, default=1, help="torch threads (%(default)s)")

    demos = sub.add_parser("demos", help="make and inspect demonstrations").add_subparsers(
        dest="action", required=True, parser_class=_Parser)
    dc = demos.add_parser("collect", help="roll an expert out into a demonstrations file")
    src = dc.add_mutually_exclusive_group(required=True)
    src.add_argument("--expert", help="directory of `bcgail expert train`")
    src.add_argument("--sb3", help="a Stable-Baselines3 model .zip (needs the sb3 extra; "
                                   "SB3 zips hold pickles: use only files you trust)")
    src.add_argument("--planner", choices=["astar", "pursuit"],
                     help="a built-in planner: astar, the optimal Key-Door expert; pursuit, "
                          "the CarRacingFast-v0 driver")
    dc.add_argument("--algo", default=None,
                    help="the SB3 class of --sb3: PPO, SAC, A2C, TD3, DDPG or DQN")
    dc.add_argument("--env", required=True, help="gymnasium id the expert acts in")
    dc.add_argument("--episodes", type=_int, required=True, help="whole episodes to record")
    dc.add_argument("--out", required=True, help="new .npz file")
    dc.add_argument("--seed", type=_int, default=0, help="seed of the first episode (%(default)s)")
    dc.add_argument("--stochastic", action="store_true",
                    help="sample actions instead of taking the mean")
    dc.add_argument("--random-episodes", type=_int, default=20,
                    help="episodes of a random policy for the score's lower anchor (%(default)s)")
    dm = demos.add_parser("import", help="convert another tool's demonstrations to our format")
    src = dm.add_mutually_exclusive_group(required=True)
    src.add_argument("--minari", help="a local Minari dataset id or folder (minari extra)")
    src.add_argument("--imitation", help="a folder saved by imitation.data.serialize.save "
                                         "(imitation extra)")
    dm.add_argument("--env", default=None,
                    help="gymnasium id (default: the dataset's, for Minari)")
    dm.add_argument("--out", required=True, help="new .npz file")
    dm.add_argument("--random-episodes", type=_int, default=20,
                    help="episodes of a random policy for the score's lower anchor (%(default)s)")
    di = demos.add_parser("info", help="print what a demonstrations file holds")
    di.add_argument("file", help="a .npz demonstrations file, or an env id for the demos "
                                 "shipped for it (built first if they ship as a recipe)")
    di.add_argument("--json", action="store_true", help="print JSON")
    dv = demos.add_parser("video", help="draw one episode of pixel or grid demos as a "
                                        "GIF or MP4 (what the agent sees)")
    dv.add_argument("file", help="a .npz demonstrations file (CarRacingFast-v0 or Key-Door), "
                                 "or an env id for the demos shipped for it")
    dv.add_argument("--out", required=True, help="new .gif or .mp4 file")
    dv.add_argument("--episode", type=_int, default=0, help="which episode, from 0 (0)")
    dv.add_argument("--max-frames", type=_int, default=None,
                    help="keep only the first N frames (default: the whole episode)")
    dv.add_argument("--fps", type=float, default=None,
                    help="frames per second (default: 25 for pixels, 4 for grids)")

    tr = sub.add_parser("train", help="train a policy from demonstrations", description=(
        "Methods: " + "; ".join(f"{m.name}: {m.summary}" for m in METHODS.values())))
    d = TrainConfig()
    # No defaults here (None): the line that starts a run says when one was taken, and
    # --config can tell a flag given from a flag left out.
    tr.add_argument("--algo", default=None, help=f"one of {', '.join(METHODS)} ({d.algo})")
    tr.add_argument("--env", default=None, help=f"gymnasium id ({d.env})")
    tr.add_argument("--demos", default=None,
                    help="demonstrations .npz (default: the file shipped for --env)")
    tr.add_argument("--n-demos", type=_int, default=None,
                    help=f"expert episodes to use, the file's first K ({d.n_demos}; "
                         "Key-Door: 200 / 350 / 500 for sizes 8 / 10 / 12)")
    tr.add_argument("--steps", type=_int, default=None,
                    help="environment steps (default: the paper's budget for --env, else 1M)")
    tr.add_argument("--seed", type=_int, default=d.seed, help="random seed (%(default)s)")
    tr.add_argument("--out", default=None,
                    help="new directory for the run (default runs/ALGO-ENV-seedS)")
    g = tr.add_argument_group("BC term (bc-gail)")
    g.add_argument("--half-life", type=_float, default=None,
                   help=f"iterations for alpha to halve {_shown('half_life')}")
    g.add_argument("--half-life-steps", type=_int, default=None,
                   help=f"the half-life in environment steps instead of iterations "
                        f"{_shown('half_life_steps')}")
    g.add_argument("--alpha", type=_float, default=None,
                   help="a constant alpha in [0, 1], never decayed (ablation)")
    g = tr.add_argument_group("discriminator (gail, bc-gail)")
    g.add_argument("--disc-warmup-iterations", type=_int, default=None,
                   help=f"iterations with the warm-up number of epochs "
                        f"{_shown('disc_warmup_iterations')}")
    g.add_argument("--disc-warmup-epochs", type=_int, default=d.disc_warmup_epochs,
                   help="discriminator epochs per warm-up iteration (%(default)s)")
    g.add_argument("--disc-epochs", type=_int, default=None,
                   help=f"discriminator epochs per iteration afterwards {_shown('disc_epochs')}")
    g.add_argument("--critic", default=None, choices=CRITICS,
                   help="bce: GAIL's discriminator and reward; wasserstein: a WGAN critic "
                        "whose signed reward is added to the env reward; logd: GAIL's "
                        "discriminator, its reward log D <= 0 added to the env reward; "
                        "potential: a state discriminator as a shaping potential, "
                        "gamma log D(s') - log D(s) added to the env reward "
                        "(bce{grid:critic})")
    g.add_argument("--imitation-coef", type=_float, default=None,
                   help=f"weight of the imitation reward added to the env reward (critics "
                        f"wasserstein, logd and potential) {_shown('imitation_coef')}")
    g.add_argument("--frozen-discriminator", action="store_true",
                   help="never train the discriminator, so its rewards are random: bc-gail's "
                        "ablation (alpha 0.5 unless --alpha is given), or with gail the "
                        "paper's untrained-GAIL control (no BC term)")
    g.add_argument("--disc-actions", default=None, choices=["executed", "sampled"],
                   help="what the discriminator and RED see of the policy's actions: "
                        "executed (clipped to the bounds, like the expert's) or sampled "
                        "(the unclipped Gaussian sample, as in the authors' code) (executed)")
    g = tr.add_argument_group("RED reward (red, sail)")
    g.add_argument("--red-sigma", type=_float, default=d.red_sigma,
                   help="sigma of exp(-sigma ||f - f_hat||^2) (%(default)s)")
    g.add_argument("--red-out-dim", type=_int, default=d.red_out_dim,
                   help="output size of the RED nets; the original RED uses 128 (%(default)s)")
    g = tr.add_argument_group("supervised BC (bc, bc-pretrain-gail)")
    # No default here: a flag's default would override the env's (CarRacing's 250).
    g.add_argument("--bc-epochs", type=_int, default=None,
                   help=f"maximum epochs ({d.bc_epochs}; CarRacingFast-v0: "
                        f"{CARRACING_DEFAULTS['bc_epochs']})")
    g.add_argument("--pretrain-obs", default=None, choices=["frozen", "raw"],
                   help="bc-pretrain-gail: frozen (the filter is fitted to the expert states "
                        "for BC and kept for GAIL) or raw (BC on raw states, then GAIL "
                        "starts a fresh running filter, as in the authors' code) (frozen)")
    _add_learner_options(tr)
    _add_run_options(tr)
    tr.add_argument("--continue-from", default=None, metavar="RUN",
                    help="go on from this finished, shorter run instead of step 0: same "
                         "settings except --steps, trained with --lr-horizon equal to this "
                         "run's --steps (a supervised bc run is copied whole); RUN is only "
                         "read")

    rn = sub.add_parser("run", help="run a suite of experiments (resumable)", description=(
        "Run every (task, method, seed) of a suite, one process per run, --workers at a "
        "time. Rerunning the same command skips finished runs and resumes unfinished ones "
        "from their checkpoints; a failed run keeps its log under OUT/logs and does not "
        "stop the others."))
    from bcgail.pipeline.suite import shipped_suites  # (a directory listing: cheap at every start)

    rn.add_argument("suite", help="a suite .toml file, or the name of a shipped suite: "
                                  + ", ".join(shipped_suites()))
    rn.add_argument("--out", default=None,
                    help="directory for the suite's runs (required unless --list)")
    rn.add_argument("--workers", type=_int, default=os.cpu_count() or 1,
                    help="runs at a time (default: the number of cores, %(default)s); with "
                         "--backend ray and --address, the cluster's CPUs decide")
    rn.add_argument("--backend", choices=["local", "ray"], default="local",
                    help="local processes, or Ray tasks of one CPU each (%(default)s)")
    rn.add_argument("--address", default=None,
                    help="Ray cluster address (e.g. ray://host:10001 or auto); default: "
                         "start a local Ray")
    rn.add_argument("--list", action="store_true", help="print the runs and exit")
    rn.add_argument("--continue-from", default=None, metavar="DIR",
                    help="the --out of a finished shorter suite (e.g. carracing-lite for "
                         "carracing): each new run goes on from its finished counterpart "
                         "there instead of step 0; runs DIR lacks start from 0. DIR is only "
                         "read")
    rn.add_argument("--tasks", type=_names, default=None,
                    help="comma-separated envs of the suite to run now (default: all); the "
                         "rest can follow with another command on the same --out")
    rn.add_argument("--methods", type=_names, default=None,
                    help="comma-separated method names of the suite to run now, e.g. "
                         "bc-gail,gail,bc first (default: all)")
    rn.add_argument("--seeds", type=_seeds, default=None,
                    help="comma-separated seeds of the suite to run now, e.g. 0 (default: "
                         "all)")
    rp = sub.add_parser("report", help="tables and figures of a suite's results")
    rp.add_argument("dirs", nargs="+", metavar="DIR",
                    help="the --out of `bcgail run`; several are pooled into one report")
    rp.add_argument("--out", default=None, help="where to write report.md and the figures "
                                                "(default: the first DIR)")
    rp.add_argument("--tasks", type=_names, default=None,
                    help="comma-separated envs to keep, in this order (default: all)")
    rp.add_argument("--methods", type=_names, default=None,
                    help="comma-separated method labels to keep, in this order (default: all)")
    rp.add_argument("--per-seed", action="store_true",
                    help="draw every seed's training curve instead of a min-max band")
    rp.add_argument("--svg", action="store_true",
                    help="also write each figure as SVG (default: PNG only)")
    rp.add_argument("--save-runs", default=None, metavar="ARCHIVE",
                    help="also copy each finished run's small files (config, final "
                         "evaluation, metrics packed as .npz, the trained policy; no "
                         "checkpoints) into "
                         "ARCHIVE, a suite "
                         "directory to commit beside the report: `bcgail report ARCHIVE` "
                         "rebuilds it, and `cp -r ARCHIVE/. OUT/` lets `bcgail run` resume "
                         "the grid elsewhere (one DIR only)")

    ev = sub.add_parser("eval", help="evaluate a trained run")
    ev.add_argument("run_dir", nargs="?", metavar="RUN", default=None,
                    help="directory of `bcgail train` (or pass it as --run)")
    ev.add_argument("--run", default=None, help=argparse.SUPPRESS)
    ev.add_argument("--json", action="store_true",
                    help="print JSON with every episode's return and length")
    ev.add_argument("--video", default=None, metavar="FILE",
                    help="also write the episodes as a video: FILE.mp4 or FILE.gif "
                         "(MuJoCo renders offscreen; set MUJOCO_GL=egl or osmesa if the "
                         "default fails)")
    ev.add_argument("--video-episodes", type=_int, default=1,
                    help="how many of the episodes go into --video (%(default)s)")
    ev.add_argument("--video-max-frames", type=_int, default=None,
                    help="keep only the first N frames of --video, to keep a GIF small "
                         "(default: all of its episodes)")
    ev.add_argument("--episodes", type=_int, default=20, help="episodes (%(default)s)")
    ev.add_argument("--seed", type=_int, default=10_000, help="seed of the first episode")
    ev.add_argument("--deterministic", action="store_true", help="mean actions")
    ev.add_argument("--demos", default=None,
                    help="demos whose anchors give the normalised score (default: the run's)")
    return parser


def _config_from_args(args: argparse.Namespace, algo: str) -> TrainConfig:
    names = {f.name for f in fields(TrainConfig)}
    values = {k: v for k, v in vars(args).items() if k in names and v is not None}
    values["algo"] = algo
    # The method's rules (learner, alpha, frozen discriminator, ...) are checked in one
    # place for the CLI and suites alike: bcgail.algos.registry.resolve, called by prepare.
    if "half_life_steps" in values:
        if "half_life" in values:
            raise UserError("pass --half-life or --half-life-steps, not both")
        values["half_life"] = None
    # The env's own defaults (the grid world's) or the --config file, then flags, --set.
    return _final_config(args, values)


def _saved_settings(args: argparse.Namespace) -> dict[str, Any]:
    """The settings of ``--config FILE`` (read once), or {} without it."""
    if getattr(args, "config", None) is None:
        return {}
    if getattr(args, "_saved", None) is None:
        from bcgail.overrides import read_config_file

        args._saved = read_config_file(args.config)
    return args._saved


def _given_dests(args: argparse.Namespace) -> set[str]:
    """The option dests given on the command line (not defaulted): parsed again with every
    default suppressed, so that only what was typed is left in the namespace."""

    def suppress(parser: argparse.ArgumentParser) -> None:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for child in action.choices.values():
                    suppress(child)
            else:
                action.default = argparse.SUPPRESS

    parser = build_parser()
    suppress(parser)
    argv = getattr(args, "argv", None)
    return set(vars(parser.parse_args(sys.argv[1:] if argv is None else argv)))


def _final_config(args: argparse.Namespace, values: dict[str, Any]) -> TrainConfig:
    """The run's config: the ``--config`` file's settings (else the env's defaults), then
    the flags given, then ``--set`` (type-checked here, range-checked by validate)."""
    from bcgail.overrides import name_set_flags, parse_sets

    sets = parse_sets(getattr(args, "set", None) or [])
    saved = _saved_settings(args)
    explicit = dict(values)
    if saved:
        # A flag's default must not undo the file's value: keep only flags typed.
        given = _given_dests(args)
        explicit = {k: v for k, v in values.items() if k in given or k == "algo"}
    if sets.get("half_life") is not None and sets.get("half_life_steps") is not None:
        raise UserError("--set half_life and half_life_steps together: give one of them")
    explicit.update(sets)
    # A half-life given one way switches the other way off, the env's or the file's too
    # (else the grid world's 200k-step half-life would silently win over --half-life).
    if explicit.get("half_life_steps") is not None:
        explicit["half_life"] = None
    elif explicit.get("half_life") is not None:
        explicit["half_life_steps"] = None
    if saved:
        config = TrainConfig.from_dict({**saved, **explicit})
    else:
        config = TrainConfig.for_env(explicit.pop("env", TrainConfig.env), **explicit)
    if sets or saved:
        # Checked now, so that the message can name --set gamma (there is no --gamma).
        try:
            config.validate()
        except UserError as exc:
            flags = {o for a in build_parser()._subparsers._group_actions[0].choices["train"]
                     ._actions for o in a.option_strings}
            raise UserError(name_set_flags(str(exc), flags, sets)) from None
    return config


def _print_final(final: dict[str, Any], out: Path) -> None:
    line = (f"eval over {final['episodes']} episodes: return {final['return_mean']:.1f} "
            f"+- {final['return_std']:.1f}")
    if "normalized_score" in final:
        line += (f"; expert-normalised score {final['normalized_score']:.3f} (expert "
                 f"{final['expert_return']:.1f}, random {final['random_return']:.1f})")
    print(line)
    if final.get("steps_per_s"):
        print(f"{final['env_steps']} env steps in {final['loop_time_s']:.0f} s "
              f"({final['steps_per_s']:.0f} steps/s); results in {out}")
    else:
        print(f"trained in {final['train_time_s']:.0f} s; results in {out}")


def _episodes_in(path: str) -> int | None:
    """How many trajectories a demos file holds (reads one small array), or None."""
    import numpy as np

    try:
        with np.load(path, allow_pickle=False) as f:
            return int(len(f["episode_lengths"]))
    except (OSError, KeyError, ValueError):
        return None


def cmd_train(args: argparse.Namespace, algo: str | None) -> int:
    """``bcgail train`` and ``bcgail expert train``."""
    from bcgail.algos.registry import method_for

    if algo is None:  # train without --algo: the --config file's, else the default
        algo = _saved_settings(args).get("algo") or TrainConfig.algo
    # A typo fails here, before torch and the envs are imported (0.1 s instead of 1.7 s).
    method_for(algo)
    config = _config_from_args(args, algo)

    import bcgail.progress as show
    from bcgail.pipeline import training

    out = Path(args.out or f"runs/{algo}-{config.env}-seed{config.seed}")
    prep = training.prepare(config, out, getattr(args, "continue_from", None))
    if prep.continue_from is not None:
        print(f"continuing {prep.continue_from} into {out}", file=sys.stderr, flush=True)
    cfg, sets = prep.config, set(getattr(args, "set", None) or [])
    from_file = bool(_saved_settings(args))
    print(show.start_line(
        cfg, prep.method, out, resuming=prep.resume or prep.continue_from is not None,
        env_given=args.env is not None or from_file or any(x.startswith("env=") for x in sets),
        steps_given=(args.steps is not None or from_file
                     or any(x.startswith("steps=") for x in sets)),
        demos_total=_episodes_in(cfg.demos) if prep.demos is not None else None,
        threads=cfg.threads),
        file=sys.stderr, flush=True)
    if prep.method.supervised:
        progress: Any = show.EpochProgress(cfg.bc_epochs, cfg.bc_patience, args.quiet,
                                           args.log_every)
    else:
        def run_progress(started: float | None = None) -> show.RunProgress:
            return show.RunProgress(cfg.iterations * cfg.batch_size, cfg.iterations,
                                    show.warmup_for(cfg, prep.method), args.quiet,
                                    args.log_every, started=started,
                                    show_alpha=prep.method.bc_term)

        if prep.method.pretrain_bc:
            # BC first, shown by epoch like supervised bc, then the loop's iterations.
            progress = show.PretrainProgress(
                show.EpochProgress(cfg.bc_epochs, cfg.bc_patience, args.quiet, args.log_every,
                                   label="BC pretraining: "), run_progress)
        else:
            progress = run_progress()
    evaluating: list[show.EvalProgress] = []

    def on_eval(episode: int, episode_return: float) -> None:
        if not evaluating:  # training has ended: its bar goes, the evaluation's comes
            progress.close()
            evaluating.append(show.EvalProgress(cfg.eval_episodes, args.quiet))
        evaluating[0](episode, episode_return)

    try:
        final = training.run(prep, progress, tensorboard=not args.no_tensorboard,
                             on_eval=on_eval,
                             on_bc_epoch=progress.epoch
                             if isinstance(progress, show.PretrainProgress) else None)
    finally:
        progress.close()
        for bar in evaluating:
            bar.close()
    _print_final(final, out)
    return 0


def _check_new_file(out: Path) -> None:
    if out.exists():
        raise UserError(f"--out {out} already exists; pass a new file name or delete it")
    if not can_create(out):
        raise UserError(f"cannot create {out} (no write permission or a file in the way); "
                        "pass an --out in a writable directory")


def _report_written(demos, out: Path) -> None:  # type: ignore[no-untyped-def]
    s = demos.summary()
    line = (f"wrote {out}: {s['episodes']} episodes, {s['transitions']} transitions, return "
            f"{s['return']['mean']:.1f} +- {s['return']['std']:.1f}")
    if s["random_return"]:
        line += f" (random {s['random_return']['mean']:.1f})"
    print(line)


def cmd_demos_collect(args: argparse.Namespace) -> int:
    """``bcgail demos collect``: from one of our experts or from an SB3 model."""
    from bcgail.data.demonstrations import save_demos
    from bcgail.envs import check_env_id, make_env
    from bcgail.experts.collect import collect_demos, load_expert, record_demos

    check_env_id(args.env)
    out = Path(args.out)
    _check_new_file(out)
    if args.episodes < 1 or args.random_episodes < 1:
        raise UserError("--episodes and --random-episodes must be positive")
    if args.planner == "pursuit":
        from bcgail.envs.carracing.registry import ENV_ID, is_carracing_fast
        from bcgail.experts.pursuit import pursuit_actor

        if args.algo is not None or args.stochastic:
            raise UserError("--algo and --stochastic do not apply to --planner; drop them")
        if not is_carracing_fast(args.env):
            raise UserError(f"--planner pursuit drives {ENV_ID}, not {args.env}; pass --env "
                            f"{ENV_ID}")
        demos = record_demos(args.env, None, args.episodes, args.seed,
                             {"kind": "planner", "planner": "pursuit"}, args.random_episodes,
                             bind=pursuit_actor)
    elif args.planner is not None:
        from bcgail.envs.keydoor.astar import AStarExpert
        from bcgail.envs.keydoor.env import keydoor_size

        if args.algo is not None or args.stochastic:
            raise UserError("--algo and --stochastic do not apply to --planner; drop them")
        if keydoor_size(args.env) is None:
            raise UserError(f"--planner astar plans in the Key-Door grid world, not "
                            f"{args.env}; pass --env KeyDoor-8x8-v0 (or 10x10, 12x12)")
        # for_env: the reference task's id (KeyDoorRef-*) plans with the key opening the door.
        demos = record_demos(args.env, AStarExpert.for_env(args.env), args.episodes, args.seed,
                             {"kind": "planner", "planner": "astar"}, args.random_episodes)
    elif args.sb3 is not None:
        from bcgail.data.importers import sb3_actor

        if args.algo is None:
            raise UserError("--sb3 needs --algo (PPO, SAC, A2C, TD3, DDPG or DQN)")
        env = make_env(args.env)
        act = sb3_actor(args.sb3, args.algo, env, not args.stochastic)
        demos = record_demos(args.env, act, args.episodes, args.seed,
                             {"kind": "sb3", "model": str(args.sb3), "algo": args.algo,
                              "deterministic": not args.stochastic}, args.random_episodes)
    else:
        if args.algo is not None:
            raise UserError("--algo applies to --sb3 only; drop it")
        agent, config = load_expert(args.expert)
        if config.get("env") not in (None, args.env):
            raise UserError(f"the expert was trained on {config['env']}, not {args.env}; "
                            f"pass --env {config['env']}")
        demos = collect_demos(agent, args.env, args.episodes, args.seed, not args.stochastic,
                              args.random_episodes, {"expert": str(args.expert)})
    save_demos(demos, out)
    _report_written(demos, out)
    return 0


def cmd_demos_import(args: argparse.Namespace) -> int:
    """``bcgail demos import``: Minari or imitation data into our format."""
    from bcgail.data.demonstrations import save_demos
    from bcgail.data.importers import from_imitation, from_minari
    from bcgail.envs import check_env_id

    out = Path(args.out)
    _check_new_file(out)
    if args.random_episodes < 1:
        raise UserError("--random-episodes must be positive")
    if args.env is not None:
        check_env_id(args.env)
    if args.minari is not None:
        demos = from_minari(args.minari, args.env, args.random_episodes)
    else:
        if args.env is None:
            raise UserError("--imitation needs --env (its files do not name the environment)")
        demos = from_imitation(args.imitation, args.env, args.random_episodes)
    save_demos(demos, out)
    _report_written(demos, out)
    return 0


def _demos_file(name: str) -> str:
    """A demos command's FILE argument: the path itself, or, for an env id that is not a
    path, the demonstrations shipped for that env (built from their recipe if need be)."""
    from bcgail.shipped import shipped_demos, shipped_envs

    if Path(name).exists() or name.endswith(".npz"):
        return name  # a path: load_demos says what is wrong with it, if anything
    if name in shipped_envs():
        return str(shipped_demos(name))
    raise UserError(f"{name} is neither a file nor an env with shipped demonstrations "
                    f"({', '.join(shipped_envs())}); check the path")


def cmd_demos_info(args: argparse.Namespace) -> int:
    """``bcgail demos info``."""
    from bcgail.data.demonstrations import load_demos

    args.file = _demos_file(args.file)
    s = load_demos(args.file).summary()
    if args.json:
        print(json.dumps(s, indent=2))
        return 0
    print(f"file:          {args.file}")
    print(f"env:           {s['env_id']}")
    print(f"episodes:      {s['episodes']} ({s['terminated_episodes']} terminated, "
          f"{s['episodes'] - s['terminated_episodes']} truncated)")
    print(f"transitions:   {s['transitions']} (length mean {s['episode_length']['mean']:.1f}, "
          f"min {s['episode_length']['min']}, max {s['episode_length']['max']})")
    print(f"observations:  {s['observation_shape']}")
    print(f"actions:       {s['action']}")
    r = s["return"]
    print(f"return:        {r['mean']:.2f} +- {r['std']:.2f} (min {r['min']:.2f}, "
          f"max {r['max']:.2f})")
    labels = {"expert_return": "expert_return", "expert_return_sampled": "expert_sample",
              "random_return": "random_return", "random_gaussian_return": "random_gauss"}
    notes = {"expert_return_sampled": " (the same expert and starts with sampled actions)",
             "random_return": " (uniform-random actions: the anchor of our normalised score)",
             "random_gaussian_return": " (the untrained Gaussian policy, std 1, unclipped: "
                                       "the paper's Random row)"}
    for key, label in labels.items():
        if s.get(key):
            print(f"{label + ':':<15}{s[key]['mean']:.2f} +- {s[key]['std']:.2f} over "
                  f"{s[key]['episodes']} episodes{notes.get(key, '')}")
    print(f"source:        {json.dumps(s['source'])}")
    return 0


def cmd_demos_video(args: argparse.Namespace) -> int:
    """``bcgail demos video``: one episode's stored observations as a GIF or MP4."""
    import numpy as np

    from bcgail.data.demonstrations import load_demos
    from bcgail.video import check_video_path, demo_frames, write_video

    out = check_video_path(args.out)
    if args.max_frames is not None and args.max_frames < 1:
        raise UserError(f"--max-frames must be positive, got {args.max_frames}")
    if args.fps is not None and not args.fps > 0:
        raise UserError(f"--fps must be positive, got {args.fps}")
    args.file = _demos_file(args.file)
    demos = load_demos(args.file)
    n = len(demos.episode_lengths)
    if not 0 <= args.episode < n:
        raise UserError(f"--episode {args.episode}: {args.file} holds episodes 0 to {n - 1}")
    start = int(demos.episode_lengths[:args.episode].sum())
    stop = start + int(demos.episode_lengths[args.episode])
    if args.max_frames is not None:
        stop = min(stop, start + args.max_frames)
    obs = demos.observations[start:stop]
    frames = demo_frames(obs)
    fps = args.fps if args.fps is not None else (25.0 if np.asarray(obs).ndim == 4 else 4.0)
    write_video(out, frames, fps)
    print(f"wrote {out}: episode {args.episode}, {len(frames)} frames "
          f"(return {float(demos.episode_returns[args.episode]):.1f})")
    return 0


def _eval_anchors(args: argparse.Namespace, config: dict[str, Any], run: Path
                  ) -> tuple[float, float, str] | None:
    """(expert, random, where from) for the normalised score of ``bcgail eval``.

    ``--demos`` first; else the run's own demos file; else, when that path does not exist
    here (a run copied from another machine), the anchors its ``final.json`` recorded.
    """
    from bcgail.data.demonstrations import load_demos

    path = args.demos or config.get("demos")
    if path and (args.demos or Path(path).is_file()):
        meta = load_demos(path).metadata
        expert, random = meta.get("expert_return"), meta.get("random_return")
        return (expert["mean"], random["mean"], str(path)) if expert and random else None
    final_path = run / "final.json"
    if final_path.is_file():
        try:
            final = json.loads(final_path.read_text())
        except (OSError, json.JSONDecodeError):
            return None
        if final.get("expert_return") is not None and final.get("random_return") is not None:
            return final["expert_return"], final["random_return"], str(final_path)
    return None


def cmd_eval(args: argparse.Namespace) -> int:
    """``bcgail eval RUN``: the run's policy over fresh episodes, optionally as a video."""
    if args.run_dir and args.run and Path(args.run_dir) != Path(args.run):
        raise UserError(f"two runs given ({args.run_dir} and --run {args.run}); pass one")
    run_arg = args.run_dir or args.run
    if run_arg is None:
        raise UserError("name the run to evaluate: bcgail eval RUN (the --out of "
                        "`bcgail train`)")
    if args.episodes < 1:
        raise UserError(f"--episodes must be positive, got {args.episodes}")
    video = None
    if args.video is not None:
        from bcgail.video import check_video_path

        video = check_video_path(args.video)
        if not 1 <= args.video_episodes <= args.episodes:
            raise UserError(f"--video-episodes must lie in [1, --episodes={args.episodes}], "
                            f"got {args.video_episodes}")
    if args.video_max_frames is not None and args.video_max_frames < 1:
        raise UserError(f"--video-max-frames must be positive, got {args.video_max_frames}")
    import numpy as np

    from bcgail.envs.factory import env_with_kwargs
    from bcgail.evaluation import agent_actor, normalized_score, run_episodes
    from bcgail.experts.collect import load_expert

    run = Path(run_arg)
    agent, config = load_expert(run)
    anchors = _eval_anchors(args, config, run)
    env_id = env_with_kwargs(config["env"], config.get("env_kwargs"))
    frames: list[Any] = []
    if video is not None:
        from bcgail.video import first_frame_or_error, render_env

        # GIFs are played at 25 frames/s at most and get big: smaller frames for them.
        gif = video.suffix.lower() == ".gif"
        env = render_env(env_id, *((320, 240) if gif else (480, 360)))
        first_frame_or_error(env)
    else:
        from bcgail.envs import make_env

        env = make_env(env_id)
    # The same generator and seeds as bcgail.evaluation.evaluate: with or without --video,
    # the returns are the same.
    act = agent_actor(agent, env, np.random.default_rng(args.seed), args.deterministic)
    done: list[int] = []
    fps = float(env.metadata.get("render_fps") or 30)
    # Render only the frames that are kept: offscreen rendering without a GPU costs far
    # more than a simulation step. At most 30 frames/s (25 for GIF, whose players cap it).
    every = max(1, int(np.ceil(fps / (25 if video is not None and
                                      video.suffix.lower() == ".gif" else 30))))
    ticks = [0]

    def on_frame() -> None:
        full = args.video_max_frames is not None and len(frames) >= args.video_max_frames
        if video is not None and len(done) < args.video_episodes and not full:
            if ticks[0] % every == 0:
                frames.append(env.render())
            ticks[0] += 1

    def on_episode(k: int, episode_return: float) -> None:
        done.append(k)
        ticks[0] = 0  # every episode's video starts at its first frame

    result, _ = run_episodes(env, act, args.episodes, args.seed, on_episode=on_episode,
                             on_frame=on_frame)
    env.close()
    record: dict[str, Any] = {
        "run": str(run), "env": config["env"], "algo": config.get("algo"),
        "episodes": args.episodes, "seed": args.seed, "deterministic": args.deterministic,
        "return_mean": result.mean, "return_std": result.std,
        "returns": result.returns, "lengths": result.lengths}
    if anchors is not None:
        record.update(expert_return=anchors[0], random_return=anchors[1],
                      anchors_from=anchors[2],
                      normalized_score=normalized_score(result.mean, anchors[0], anchors[1]))
    if video is not None:
        from bcgail.video import write_video

        write_video(video, frames, fps / every)
        record["video"] = str(video)
    if args.json:
        print(json.dumps(record, indent=2))
        return 0
    line = f"{config['env']} {config.get('algo')}: return {record['return_mean']:.1f} +- " \
           f"{record['return_std']:.1f} over {args.episodes} episodes"
    if anchors is not None:
        line += (f"; expert-normalised score {record['normalized_score']:.3f} (anchors from "
                 f"{anchors[2]})")
    print(line)
    if video is not None:
        print(f"wrote {video}: {args.video_episodes} episode(s), {len(frames)} frames at "
              f"{fps / every:.0f} frames/s")
    return 0


def _one_line(exc: Exception) -> str:
    return " ".join(str(exc).split())


def cmd_run(args: argparse.Namespace) -> int:
    """``bcgail run``: every run of a suite; exit 1 if any failed."""
    from bcgail.pipeline.runner import DONE, FAILED, last_lines, lock_suite_dir, run_suite
    from bcgail.pipeline.suite import load_suite, select_runs

    suite = select_runs(load_suite(args.suite), args.tasks, args.methods, args.seeds)
    if args.list:
        for spec in suite.runs:
            learner = f" learner={spec.config.learner}" if spec.config.learner else ""
            print(f"{spec.key}  algo={spec.config.algo}{learner} steps={spec.config.steps}")
        return 0
    if args.out is None:
        raise UserError("bcgail run needs --out DIR, the directory for the suite's runs "
                        "(rerunning with the same --out resumes them)")
    out = Path(args.out)
    # Locked before the first line, so a second runner on the same --out prints only its
    # error (run_suite takes the lock again, a no-op in this process).
    lock_suite_dir(out, args.workers, args.backend, args.address)
    print(f"suite {suite.name}: {len(suite.runs)} runs into {out} ({args.backend}, "
          f"{args.workers} at a time)", file=sys.stderr)
    states = run_suite(suite, out, args.workers, args.backend, args.address,
                       continue_from=Path(args.continue_from) if args.continue_from else None)
    failed = [s for s in states if s.status == FAILED]
    done = sum(s.status == DONE for s in states)
    print(f"{done}/{len(states)} runs done, {len(failed)} failed", file=sys.stderr)
    for s in failed:
        print(f"failed: {s.spec.key} (exit {s.returncode}); log {s.log}: {last_lines(s.log)}",
              file=sys.stderr)
    return 1 if failed or done < len(states) else 0


def cmd_report(args: argparse.Namespace) -> int:
    """``bcgail report``: report.md and figures from a suite's runs."""
    from bcgail.pipeline.reporting import write_report

    if args.save_runs is not None and len(args.dirs) != 1:
        raise UserError("--save-runs takes the runs of one suite directory; pass one DIR")
    path = write_report([Path(d) for d in args.dirs], Path(args.out) if args.out else None,
                        tasks=args.tasks, methods=args.methods, per_seed=args.per_seed,
                        svg=args.svg)
    print(f"wrote {path}")
    if args.save_runs is not None:
        from bcgail.pipeline.archive import save_runs

        saved = save_runs(Path(args.dirs[0]), Path(args.save_runs))
        print(f"saved {len(saved)} finished runs to {args.save_runs}")
    return 0


def cmd_expert_distil(args: argparse.Namespace) -> int:
    """``bcgail expert distil``: DAgger from the pursuit driver into a CNN policy."""
    import torch

    from bcgail.experts.dagger import distil_pursuit

    settings = DaggerSettings(**{f: getattr(args, f) for f in (
        "rounds", "n_envs", "steps", "epochs", "eval_episodes", "beta_decay", "seed")})
    try:
        settings.validate()
    except ValueError as exc:
        raise UserError(f"{exc}; see `bcgail expert distil --help`") from None
    if args.threads < 1:
        raise UserError(f"--threads must be positive, got {args.threads}")
    out = Path(args.out)
    if out.exists():
        raise UserError(f"{out} exists; pass a new directory to --out")
    torch.set_num_threads(args.threads)

    def progress(r: dict) -> None:
        ret = "-" if r["episode_return"] is None else f"{r['episode_return']:.1f}"
        print(f"round {r['round']}: driver {r['driver_fraction']:.2f} of steps, episode "
              f"return {ret}, {r['labelled_states']} labelled states, val loss "
              f"{r['val_loss']:.3f} ({r['time_drive'] + r['time_fit']:.0f} s)", flush=True)

    distil_pursuit(out, settings, on_round=progress)
    final = json.loads((out / "final.json").read_text())
    print(f"expert in {out}: mean-action return {final['eval_return_mean']:.1f} +- "
          f"{final['eval_return_std']:.1f} over {final['eval_episodes']} tracks")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    try:
        args = build_parser().parse_args(argv)
    except BrokenPipeError:  # `bcgail train --help-settings | head`
        return _closed_pipe()
    # Kept for --config, which parses them again to tell typed flags from defaults.
    args.argv = list(sys.argv[1:] if argv is None else argv)
    commands = {"expert": lambda: (cmd_expert_distil(args) if args.action == "distil"
                                   else cmd_train(args, "ppo")),
                "demos": lambda: {"collect": cmd_demos_collect, "import": cmd_demos_import,
                                  "info": cmd_demos_info,
                                  "video": cmd_demos_video}[args.action](args),
                "train": lambda: cmd_train(args, args.algo), "eval": lambda: cmd_eval(args),
                "run": lambda: cmd_run(args), "report": lambda: cmd_report(args)}
    try:
        status = commands[args.command]()
        sys.stdout.flush()  # here, so that a closed pipe is met inside the handlers below
        return status
    except UserError as exc:
        sys.stderr.write(f"error: {_one_line(exc)}\n")
        return 2
    except NumericalError as exc:
        sys.stderr.write(f"error: {_one_line(exc)}\n")
        return 3
    except KeyboardInterrupt:
        sys.stderr.write("interrupted\n")
        return 130
    except BrokenPipeError:  # `bcgail run SUITE --list | head`
        return _closed_pipe()


def _closed_pipe() -> int:
    """The reader of stdout went away: stop quietly (status 141, as a shell reports
    SIGPIPE), pointing stdout at /dev/null so the interpreter's last flush cannot fail."""
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 141


if __name__ == "__main__":
    raise SystemExit(main())
