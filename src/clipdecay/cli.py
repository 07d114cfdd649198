"""clipdecay: train one run, run a suite's grid, list suites and runs, write the report.

Every input is checked before any training starts; a bad one is a one-line error and exit code 2.
A run that fails while training exits with 1 (its ``result.json`` holds the traceback).
"""

from __future__ import annotations

import argparse
import functools
import sys
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from clipdecay import rundir, runner
from clipdecay.engines import compile_cache, engine
from clipdecay.extras import MissingExtra, needs
from clipdecay.registry import env_spaces
from clipdecay.schedules import schedule_types_help
from clipdecay.spec import SpecError, load_suite, packaged_suites, parse_overrides

DEFAULT_OUT = Path("runs")
NO_COMPILE_CACHE_HELP = (
    f"jax engine: compile in every process, without JAX's persistent cache (default: cached in "
    f"$XDG_CACHE_HOME/clipdecay/jax; {compile_cache.ENV_VAR}=0 turns it off too, a path moves it)"
)


class UsageError(Exception):
    """Bad input found before any work started."""


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="clipdecay", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)

    train = commands.add_parser("train", help="train one run with a suite's hyperparameters for the task")
    train.add_argument("--env", required=True, help="a task of the suite, or any Gymnasium id (suite defaults)")
    train.add_argument("--schedule", required=True, help="a schedule of the suite: constant, linear, exponential")
    train.add_argument("--seed", type=int, default=0, help="the run's seed (default: 0)")
    train.add_argument("--suite", default="paper", help="a packaged suite's name or a suite file (default: paper)")
    train.add_argument("--timesteps", type=int, help="total env steps (default: the suite's budget)")
    train.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output root (default: runs)")
    train.add_argument("--engine", help="training engine (default: the suite's, sb3)")
    train.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override a spec field; repeatable"
    )
    train.add_argument("--tensorboard", type=Path, metavar="DIR", help="also write SB3's TensorBoard logs here")
    train.add_argument("--quiet", action="store_true", help="no progress bar")
    train.add_argument("--no-compile-cache", action="store_true", help=NO_COMPILE_CACHE_HELP)

    run = commands.add_parser(
        "run", help="run a suite's grid (envs x schedules x seeds) on local cores or a Ray cluster; resumable"
    )
    run.add_argument("suite", help="a packaged suite's name or a suite file")
    run.add_argument("--envs", nargs="+", metavar="ENV", help="tasks of the suite to run (default: all)")
    run.add_argument("--schedules", nargs="+", metavar="NAME", help="schedules of the suite (default: all)")
    seeds = run.add_mutually_exclusive_group()
    seeds.add_argument("--seeds", type=int, metavar="N", help="seeds 0..N-1 (default: the suite's)")
    seeds.add_argument("--seed-list", type=int, nargs="+", metavar="SEED", help="exactly these seeds")
    run.add_argument("--workers", type=int, help="runs at a time (default: one per core)")
    run.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output root (default: runs)")
    run.add_argument("--engine", help="training engine (default: the suite's)")
    run.add_argument("--executor", choices=runner.EXECUTORS, default="local", help="local processes or Ray")
    run.add_argument("--ray-address", help="join this Ray cluster (auto: the one 'ray start' made here)")
    run.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override a spec field; repeatable"
    )
    run.add_argument(
        "--gym-packages", nargs="+", default=[], metavar="MODULE", help="modules that register extra Gymnasium ids"
    )
    run.add_argument("--quiet", action="store_true", help="no progress bar (one line per finished run still)")
    run.add_argument("--no-compile-cache", action="store_true", help=NO_COMPILE_CACHE_HELP)

    listing = commands.add_parser(
        "list", help="the packaged suites and the schedule types, or the runs of one suite and their status"
    )
    listing.add_argument("suite", nargs="?", help="a packaged suite's name or a suite file")
    listing.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output root to read run status from")
    listing.add_argument("--as-train-args", action="store_true", help="one line of clipdecay train arguments per run")

    report = commands.add_parser("report", help="Table 1, figures and report.html from a directory of runs")
    report.add_argument("runs", type=Path, help="a directory of run directories (or of rl-zoo3 logs)")
    report.add_argument("--out", type=Path, help="where the report goes (default: RUNS/report)")
    report.add_argument(
        "--format",
        default="md,html,csv,tex",
        help="comma-separated: md, html, csv, tex; the figures come with md or html",
    )
    report.add_argument(
        "--schedule-label",
        action="append",
        default=[],
        metavar="FOLDER=SCHEDULE",
        help="the schedule of an rl-zoo3 run folder (name or path under RUNS), e.g. CartPole-v1_3=linear; repeatable",
    )
    report.add_argument(
        "--authors",
        type=Path,
        metavar="PATH",
        help="an rl-zoo3 folder of the paper authors' runs: drawn over our learning curves, placed among our seeds",
    )
    report.add_argument(
        "--reference",
        type=Path,
        metavar="TABLE1_CSV",
        help="a table1.csv of an earlier report: says per cell whether our mean lies inside its interval",
    )
    report.add_argument(
        "--preregistered",
        type=Path,
        metavar="PREREG_MD",
        help="a pre-registration (docs/preregistration.md): its hypotheses tested on the runs of its runs root, "
        "in a confirmatory section before the exploratory ones",
    )
    compress = commands.add_parser(
        "compress", help="gzip the CSV files of every finished run under a directory (to commit results small)"
    )
    compress.add_argument("runs", type=Path, help="a directory of run directories")
    compress.add_argument(
        "--summarize-episodes",
        action="store_true",
        help=(
            "first replace each done run's monitor.csv (one row per training episode) by episodes_by_update.csv "
            "(one row per PPO update: episodes ended, the sum of their returns, the mean of the last 100), which "
            "keeps the report's metrics (episodes and curve_mean exactly, mean_all and last100 to float "
            "rounding) and the last-100 curve at each update; lost for good: each episode's own return, length, "
            "wall time and env index, so the learning curves become step functions between updates. Failed runs "
            "keep their monitor.csv."
        ),
    )
    return parser


def _compress(args: argparse.Namespace) -> int:
    if not args.runs.is_dir():
        raise UsageError(f"runs: {args.runs} is not a directory")
    finished = sorted(path.parent for path in args.runs.rglob(rundir.RESULT_FILE))
    if args.summarize_episodes:
        done = [run_dir for run_dir in finished if rundir.is_done(run_dir)]
        summarized = sum(rundir.summarize_episodes(run_dir) is not None for run_dir in done)
        print(
            f"summarized the episodes of {summarized} done run(s) under {args.runs} "
            f"({len(done) - summarized} already were; {len(finished) - len(done)} failed run(s) left as they are)"
        )
    written = sum(len(rundir.compress(run_dir)) for run_dir in finished)
    print(f"compressed {written} file(s) in {len(finished)} finished run(s) under {args.runs}")
    return 0


def _check_envs(env_ids: Sequence[str]) -> None:
    """Make each task's env once (``registry.env_spaces``) before any engine is imported: a task whose
    extra is missing (PyBullet, MuJoCo) is then an error within about a second, not after the engine's
    imports (the jax engine's take about 6 s). The engines' own checks find the spaces cached."""
    for env_id in sorted(set(env_ids)):
        env_spaces(env_id)


def _train(args: argparse.Namespace) -> int:
    suite = load_suite(args.suite)
    overrides: dict[str, Any] = parse_overrides(args.set)
    if args.timesteps is not None:
        if args.timesteps <= 0:
            raise UsageError(f"--timesteps: expected a positive number of env steps, got {args.timesteps}")
        overrides["total_timesteps"] = args.timesteps
    spec = suite.spec(args.env, args.schedule, args.seed, overrides, args.engine)
    if args.env not in suite.tasks:
        print(f"note: {args.env} is not a task of suite {suite.name!r}; using the suite's defaults", file=sys.stderr)
    if args.tensorboard is not None:
        with needs("tensorboard", "--tensorboard"):
            import tensorboard  # noqa: F401

    _check_envs([spec.env_id])
    trainer = engine(spec.engine)
    trainer.check_spec(spec)  # what the engine cannot run is an error before anything is created
    run_dir = spec.run_dir(args.out)
    if rundir.prepare(run_dir, spec.to_json()):
        print(f"already done: {run_dir} (delete it to train again)")
        return 0

    bar = None if args.quiet else _progress_bar(spec.total_timesteps, f"{spec.env_id} {spec.schedule} seed {spec.seed}")
    progress = None if bar is None else functools.partial(_show_update, bar)
    try:
        extra = {} if args.tensorboard is None else {"tensorboard_log": args.tensorboard}
        trainer.train(spec, run_dir, progress=progress, **extra)
    except Exception as err:
        print(
            f"clipdecay: run failed: {type(err).__name__}: {err} (traceback in {run_dir / rundir.RESULT_FILE})",
            file=sys.stderr,
        )
        return 1
    finally:
        if bar is not None:
            bar.close()
    result = rundir.read_result(run_dir) or {}
    print(
        f"done: {run_dir}  last100 {runner.format_metric(result.get('last100'))}  "
        f"mean_all {runner.format_metric(result.get('mean_all'))}  "
        f"episodes {result.get('episodes')}  {result.get('wall_seconds', 0):.0f}s"
    )
    return 0


def _progress_bar(total: int, label: str) -> Any:
    """A tqdm bar over env steps (its ETA comes from tqdm)."""
    from tqdm import tqdm

    return tqdm(total=total, desc=label, unit="step", unit_scale=True, dynamic_ncols=True)


def _show_update(bar: Any, row: dict[str, Any]) -> None:
    """The engine's progress callback: advance ``bar`` to the update's step, show fps, last100, clip."""
    bar.update(min(row["timestep"], bar.total) - bar.n)
    last100 = runner.format_metric(row["last100"])
    bar.set_postfix(fps=row["fps"], last100=last100, clip=f"{row['clip_range']:.3f}", refresh=False)


def _run(args: argparse.Namespace) -> int:
    if args.workers is not None and args.workers <= 0:
        raise UsageError(f"--workers: expected a positive number of processes, got {args.workers}")
    if args.seeds is not None and args.seeds <= 0:
        raise UsageError(f"--seeds: expected a positive number of seeds, got {args.seeds}")
    if args.ray_address is not None and args.executor != "ray":
        raise UsageError("--ray-address needs --executor ray")
    if args.executor == "ray":
        with needs("ray", "--executor ray"):
            import ray  # noqa: F401
        if args.ray_address is not None:
            runner.check_ray_address(args.ray_address)  # before the engines load: fails in seconds
    try:
        runner.import_gym_packages(args.gym_packages)
    except ImportError as err:
        raise UsageError(f"--gym-packages: {err}") from None
    suite = load_suite(args.suite)
    seeds = args.seed_list if args.seed_list is not None else (range(args.seeds) if args.seeds else None)
    specs = suite.expand(args.envs, args.schedules, seeds, parse_overrides(args.set), args.engine)
    _check_envs([spec.env_id for spec in specs])
    for name in sorted({spec.engine for spec in specs}):
        engine(name)  # imported now, so that a missing extra is an error before any work starts
    summary = runner.run_grid(
        specs,
        args.out,
        executor=args.executor,
        workers=args.workers,
        ray_address=args.ray_address,
        gym_packages=args.gym_packages,
        quiet=args.quiet,
    )
    print(summary.describe())
    return summary.exit_code


def _list(args: argparse.Namespace) -> int:
    if args.suite is None:
        for name in packaged_suites():
            suite = load_suite(name)
            print(f"{name}: {suite.description}\n{textwrap.indent(suite.describe(), '  ')}\n")
        print("schedule types (clip_range: {type: ..., initial: ..., ...}; or type: package.module:Class, sb3 only):")
        for kind, parameters, summary in schedule_types_help():
            print(f"  {kind}({parameters})\n      {summary}")
        return 0
    suite = load_suite(args.suite)
    for spec in suite.expand():
        if args.as_train_args:
            print(f"--suite {args.suite} --env {spec.env_id} --schedule {spec.schedule} --seed {spec.seed}")
            continue
        run_dir = spec.run_dir(args.out)
        try:
            print(f"{rundir.status(run_dir, spec.to_json()):10s} {run_dir}")
        except rundir.RunDirMismatch:  # another experiment is there: say which fields differ
            differences = rundir.spec_differences(rundir.read_spec(run_dir), spec.to_json())
            print(f"{'mismatch':10s} {run_dir} (holds another spec: {'; '.join(differences)})")
    return 0


def _report(args: argparse.Namespace) -> int:
    formats = [part.strip() for part in args.format.split(",") if part.strip()]
    if not args.runs.is_dir():
        raise UsageError(f"{args.runs}: no such directory")
    from clipdecay.analysis.report import ReportInputError, build_report

    labels = {}
    for pair in args.schedule_label:
        folder, sep, schedule = pair.partition("=")
        if not (sep and folder and schedule):
            raise UsageError(f"--schedule-label {pair!r}: expected FOLDER=SCHEDULE, e.g. CartPole-v1_3=linear")
        labels[folder] = schedule
    try:
        written = build_report(
            args.runs,
            args.out or args.runs / "report",
            formats,
            schedule_labels=labels,
            authors=args.authors,
            reference=args.reference,
            preregistered=args.preregistered,
        )
    except ReportInputError as err:  # its message starts with the option's name
        raise UsageError(f"--{err}") from None
    for kind, path in written.items():
        print(f"{kind:5s} {path}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if getattr(args, "no_compile_cache", False):
        compile_cache.turn_off()
    compile_cache.quiet_loader_log()
    command = {"train": _train, "run": _run, "list": _list, "report": _report, "compress": _compress}[args.command]
    try:
        return command(args)
    except (UsageError, SpecError, rundir.RunDirMismatch, MissingExtra, ValueError) as err:
        print(f"clipdecay: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
