"""The ``bcgail`` command line. The only module that prints for people."""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any, NoReturn

from bcgail.algos.registry import METHODS
from bcgail.atomic import can_create
from bcgail.config import CRITICS, ENCODERS, LEARNERS, TrainConfig
from bcgail.errors import NumericalError, UserError


class _Parser(argparse.ArgumentParser):
    """argparse that reports bad usage as one ``error:`` line and exit status 2."""

    def error(self, message: str) -> NoReturn:
        sys.stderr.write(f"error: {message}; see `{self.prog} --help`\n")
        raise SystemExit(2)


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


def _add_learner_options(p: argparse.ArgumentParser) -> None:
    d = TrainConfig()
    g = p.add_argument_group(
        "learner (defaults: the paper's PPO settings for MuJoCo; the Key-Door grid world "
        "has its own, listed in the README)")
    g.add_argument("--learner", default=None, choices=LEARNERS,
                   help=f"policy-gradient learner; a2c and reinforce take one pass per rollout "
                        f"and reinforce uses Monte-Carlo returns ({d.learner})")
    g.add_argument("--n-envs", type=_int, default=None, help=f"parallel envs ({d.n_envs})")
    g.add_argument("--env-workers", type=_int, default=d.env_workers,
                   help="worker processes that step blocks of envs while this process "
                        "steps one too (0: none; 1 suits two cores); a pure speed setting, "
                        "results are identical (%(default)s)")
    g.add_argument("--n-steps", type=_int, default=None,
                   help=f"steps per env per iteration ({d.n_steps})")
    g.add_argument("--epochs", type=_int, default=None, help=f"PPO epochs ({d.epochs})")
    g.add_argument("--minibatches", type=_int, default=None,
                   help=f"minibatches per epoch ({d.minibatches})")
    g.add_argument("--lr", type=_float, default=None,
                   help=f"Adam learning rate, decayed linearly to 0 ({d.lr})")
    g.add_argument("--entropy-coef", type=_float, default=None,
                   help=f"entropy bonus ({d.entropy_coef})")
    g.add_argument("--shared-trunk", action="store_true",
                   help="one trunk for actor and critic instead of two separate nets")
    g.add_argument("--encoder", default=None, choices=ENCODERS,
                   help="mlp: MLPs on the (one-hot) observation; conv: an 8-channel, "
                        "2-layer 3x3 convolution over a grid of object ids before the "
                        "policy, value and critic (mlp; Key-Door: conv)")
    g.add_argument("--eval-episodes", type=_int, default=d.eval_episodes,
                   help="episodes of the final evaluation (%(default)s)")
    g.add_argument("--eval-deterministic", action="store_true",
                   help="evaluate with mean actions (default: sampled, as in the paper)")
    g.add_argument("--no-tensorboard", action="store_true", help="skip TensorBoard events")
    g.add_argument("--quiet", action="store_true", help="no progress bar")


def build_parser() -> argparse.ArgumentParser:
    """The full ``bcgail`` argument parser."""
    parser = _Parser(prog="bcgail", description=(
        "Sample-efficient imitation learning: GAIL augmented with an annealed BC term "
        "(Jena, Liu, Sycara, CoRL 2020), its baselines, experts and demonstrations."))
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    expert = sub.add_parser("expert", help="train experts").add_subparsers(
        dest="action", required=True, parser_class=_Parser)
    et = expert.add_parser("train", help="train a PPO expert on the environment reward")
    et.add_argument("--env", required=True, help="gymnasium id, e.g. Hopper-v5")
    et.add_argument("--steps", type=_int, required=True, help="environment steps")
    et.add_argument("--seed", type=_int, default=0, help="random seed (%(default)s)")
    et.add_argument("--out", required=True, help="new directory for the expert")
    _add_learner_options(et)

    demos = sub.add_parser("demos", help="make and inspect demonstrations").add_subparsers(
        dest="action", required=True, parser_class=_Parser)
    dc = demos.add_parser("collect", help="roll an expert out into a demonstrations file")
    src = dc.add_mutually_exclusive_group(required=True)
    src.add_argument("--expert", help="directory of `bcgail expert train`")
    src.add_argument("--sb3", help="a Stable-Baselines3 model .zip (needs the sb3 extra; "
                                   "SB3 zips hold pickles: use only files you trust)")
    src.add_argument("--planner", choices=["astar"],
                     help="a built-in planner: astar, the optimal Key-Door expert")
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
    di.add_argument("file", help="a .npz demonstrations file")
    di.add_argument("--json", action="store_true", help="print JSON")

    tr = sub.add_parser("train", help="train a policy from demonstrations", description=(
        "Methods: " + "; ".join(f"{m.name}: {m.summary}" for m in METHODS.values())))
    d = TrainConfig()
    tr.add_argument("--algo", default=d.algo, help=f"one of {', '.join(METHODS)} (%(default)s)")
    tr.add_argument("--env", default=d.env, help="gymnasium id (%(default)s)")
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
                   help="iterations for alpha to halve (10)")
    g.add_argument("--half-life-steps", type=_int, default=None,
                   help="the half-life in environment steps instead of iterations")
    g.add_argument("--alpha", type=_float, default=None,
                   help="a constant alpha in [0, 1], never decayed (ablation)")
    g = tr.add_argument_group("discriminator (gail, bc-gail)")
    g.add_argument("--disc-warmup-iterations", type=_int, default=None,
                   help=f"iterations with the warm-up number of epochs "
                        f"({d.disc_warmup_iterations})")
    g.add_argument("--disc-warmup-epochs", type=_int, default=d.disc_warmup_epochs,
                   help="discriminator epochs per warm-up iteration (%(default)s)")
    g.add_argument("--disc-epochs", type=_int, default=None,
                   help=f"discriminator epochs per iteration afterwards ({d.disc_epochs})")
    g.add_argument("--critic", default=None, choices=CRITICS,
                   help="bce: GAIL's discriminator and reward; wasserstein: a WGAN critic "
                        "whose signed reward is added to the env reward (bce; Key-Door: "
                        "wasserstein)")
    g.add_argument("--imitation-coef", type=_float, default=None,
                   help=f"weight of the Wasserstein critic's reward ({d.imitation_coef})")
    g.add_argument("--frozen-discriminator", action="store_true",
                   help="ablation (bc-gail): never train the discriminator; alpha 0.5 unless "
                        "--alpha is given")
    g = tr.add_argument_group("RED reward (red, sail)")
    g.add_argument("--red-sigma", type=_float, default=d.red_sigma,
                   help="sigma of exp(-sigma ||f - f_hat||^2) (%(default)s)")
    g.add_argument("--red-out-dim", type=_int, default=d.red_out_dim,
                   help="output size of the RED nets; the original RED uses 128 (%(default)s)")
    g = tr.add_argument_group("supervised BC (bc)")
    g.add_argument("--bc-epochs", type=_int, default=d.bc_epochs,
                   help="maximum epochs (%(default)s)")
    _add_learner_options(tr)

    rn = sub.add_parser("run", help="run a suite of experiments (resumable)", description=(
        "Run every (task, method, seed) of a suite, one process per run, --workers at a "
        "time. Rerunning the same command skips finished runs and resumes unfinished ones "
        "from their checkpoints; a failed run keeps its log under OUT/logs and does not "
        "stop the others."))
    rn.add_argument("suite", help="a suite .toml file, or the name of one under suites/")
    rn.add_argument("--out", required=True, help="directory for the suite's runs")
    rn.add_argument("--workers", type=_int, default=os.cpu_count() or 1,
                    help="runs at a time (default: the number of cores, %(default)s); with "
                         "--backend ray and --address, the cluster's CPUs decide")
    rn.add_argument("--backend", choices=["local", "ray"], default="local",
                    help="local processes, or Ray tasks of one CPU each (%(default)s)")
    rn.add_argument("--address", default=None,
                    help="Ray cluster address (e.g. ray://host:10001 or auto); default: "
                         "start a local Ray")
    rn.add_argument("--list", action="store_true", help="print the runs and exit")
    rp = sub.add_parser("report", help="tables and figures of a suite's results")
    rp.add_argument("dirs", nargs="+", metavar="DIR",
                    help="the --out of `bcgail run`; several are pooled into one report")
    rp.add_argument("--out", default=None, help="where to write report.md and the figures "
                                                "(default: the first DIR)")
    rp.add_argument("--tasks", type=_names, default=None,
                    help="comma-separated envs to keep, in this order (default: all)")
    rp.add_argument("--methods", type=_names, default=None,
                    help="comma-separated method labels to keep, in this order (default: all)")

    ev = sub.add_parser("eval", help="evaluate a trained run")
    ev.add_argument("--run", required=True, help="directory of `bcgail train`")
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
    if algo in METHODS and METHODS[algo].supervised and "learner" in values:
        raise UserError("--learner does not apply to bc (supervised, no policy gradient)")
    forced = METHODS[algo].learner if algo in METHODS else None
    if forced is not None and values.get("learner", forced) != forced:
        raise UserError(f"--algo {algo} always uses the {forced} learner; drop --learner")
    if "half_life_steps" in values:
        if "half_life" in values:
            raise UserError("pass --half-life or --half-life-steps, not both")
        values["half_life"] = None
    # The env's own defaults (the grid world's), then the flags given.
    return TrainConfig.for_env(values.pop("env", TrainConfig.env), **values)


class _Progress:
    """A tqdm bar over environment steps (or BC epochs) with the run's headline numbers."""

    def __init__(self, total: int, unit: str, quiet: bool) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=total, unit=unit, disable=quiet, file=sys.stderr,
                        dynamic_ncols=True, mininterval=0.5, unit_scale=True)
        self.done = 0
        self.last_return: float | None = None

    def __call__(self, row: dict[str, Any]) -> None:
        if "val_loss" in row:
            self.bar.update(1)
            self.bar.set_postfix(train=f"{row['bc_loss']:.3f}", val=f"{row['val_loss']:.3f}")
            return
        self.bar.update(int(row["env_steps"]) - self.done)
        self.done = int(row["env_steps"])
        if row.get("episode_return") is not None:
            self.last_return = row["episode_return"]
        post = {"sps": f"{row['steps_per_s']:.0f}", "alpha": f"{row['alpha']:.3f}"}
        if self.last_return is not None:
            post["return"] = f"{self.last_return:.1f}"
        if row.get("disc_acc_expert") is not None:
            post["D_acc"] = f"{(row['disc_acc_expert'] + row['disc_acc_policy']) / 2:.2f}"
        self.bar.set_postfix(post)

    def close(self) -> None:
        self.bar.close()


def _print_final(final: dict[str, Any], out: Path) -> None:
    line = (f"eval over {final['episodes']} episodes: return {final['return_mean']:.1f} "
            f"+- {final['return_std']:.1f}")
    if "normalized_score" in final:
        line += (f"; expert-normalised score {final['normalized_score']:.3f} (expert "
                 f"{final['expert_return']:.1f}, random {final['random_return']:.1f})")
    print(line)
    if final.get("steps_per_s"):
        print(f"{final['env_steps']} env steps in {final['train_time_s']:.0f} s "
              f"({final['steps_per_s']:.0f} steps/s); results in {out}")
    else:
        print(f"trained in {final['train_time_s']:.0f} s; results in {out}")


def cmd_train(args: argparse.Namespace, algo: str) -> int:
    """``bcgail train`` and ``bcgail expert train``."""
    from bcgail import training

    config = _config_from_args(args, algo)
    out = Path(args.out or f"runs/{algo}-{config.env}-seed{config.seed}")
    prep = training.prepare(config, out)
    if prep.method.supervised:
        progress = _Progress(prep.config.bc_epochs, "epoch", args.quiet)
    else:
        progress = _Progress(prep.config.iterations * prep.config.batch_size, "step", args.quiet)
    try:
        final = training.run(prep, progress, tensorboard=not args.no_tensorboard)
    finally:
        progress.close()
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
    if args.planner is not None:
        from bcgail.envs.keydoor import keydoor_size
        from bcgail.experts.astar import AStarExpert

        if args.algo is not None or args.stochastic:
            raise UserError("--algo and --stochastic do not apply to --planner; drop them")
        if keydoor_size(args.env) is None:
            raise UserError(f"--planner astar plans in the Key-Door grid world, not "
                            f"{args.env}; pass --env KeyDoor-8x8-v0 (or 10x10, 12x12)")
        demos = record_demos(args.env, AStarExpert(), args.episodes, args.seed,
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


def cmd_demos_info(args: argparse.Namespace) -> int:
    """``bcgail demos info``."""
    from bcgail.data.demonstrations import load_demos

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
    for key in ("expert_return", "random_return"):
        if s[key]:
            print(f"{key + ':':<15}{s[key]['mean']:.2f} +- {s[key]['std']:.2f} over "
                  f"{s[key]['episodes']} episodes")
    print(f"source:        {json.dumps(s['source'])}")
    return 0


def cmd_eval(args: argparse.Namespace) -> int:
    """``bcgail eval``."""
    from bcgail.data.demonstrations import load_demos
    from bcgail.evaluation import evaluate
    from bcgail.experts.collect import load_expert
    from bcgail.training import final_record

    if args.episodes < 1:
        raise UserError(f"--episodes must be positive, got {args.episodes}")
    agent, config = load_expert(args.run)
    demos_path = args.demos or config.get("demos")
    demos = load_demos(demos_path) if demos_path else None
    result = evaluate(agent, config["env"], args.episodes, args.seed, args.deterministic)
    final = final_record(result, demos, args.deterministic)
    line = f"{config['env']} {config.get('algo')}: return {final['return_mean']:.1f} +- " \
           f"{final['return_std']:.1f} over {args.episodes} episodes"
    if "normalized_score" in final:
        line += f"; expert-normalised score {final['normalized_score']:.3f}"
    print(line)
    return 0


def _one_line(exc: Exception) -> str:
    return " ".join(str(exc).split())


def cmd_run(args: argparse.Namespace) -> int:
    """``bcgail run``: every run of a suite; exit 1 if any failed."""
    from bcgail.runner import DONE, FAILED, last_lines, run_suite
    from bcgail.suite import load_suite

    suite = load_suite(args.suite)
    if args.list:
        for spec in suite.runs:
            print(f"{spec.key}  algo={spec.config.algo} steps={spec.config.steps}")
        return 0
    out = Path(args.out)
    print(f"suite {suite.name}: {len(suite.runs)} runs into {out} ({args.backend}, "
          f"{args.workers} at a time)", file=sys.stderr)
    states = run_suite(suite, out, args.workers, args.backend, args.address)
    failed = [s for s in states if s.status == FAILED]
    done = sum(s.status == DONE for s in states)
    print(f"{done}/{len(states)} runs done, {len(failed)} failed", file=sys.stderr)
    for s in failed:
        print(f"failed: {s.spec.key} (exit {s.returncode}); log {s.log}: {last_lines(s.log)}",
              file=sys.stderr)
    return 1 if failed or done < len(states) else 0


def cmd_report(args: argparse.Namespace) -> int:
    """``bcgail report``: report.md and figures from a suite's runs."""
    from bcgail.report import write_report

    path = write_report([Path(d) for d in args.dirs], Path(args.out) if args.out else None,
                        tasks=args.tasks, methods=args.methods)
    print(f"wrote {path}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        if args.command == "expert":
            return cmd_train(args, "ppo")
        if args.command == "demos":
            return {"collect": cmd_demos_collect, "import": cmd_demos_import,
                    "info": cmd_demos_info}[args.action](args)
        if args.command == "train":
            return cmd_train(args, args.algo)
        if args.command == "eval":
            return cmd_eval(args)
        if args.command == "run":
            return cmd_run(args)
        if args.command == "report":
            return cmd_report(args)
    except UserError as exc:
        sys.stderr.write(f"error: {_one_line(exc)}\n")
        return 2
    except NumericalError as exc:
        sys.stderr.write(f"error: {_one_line(exc)}\n")
        return 3
    except KeyboardInterrupt:
        sys.stderr.write("interrupted\n")
        return 130
    raise AssertionError(args.command)


if __name__ == "__main__":
    raise SystemExit(main())
