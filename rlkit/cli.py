"""The `rlkit` command: doctor, course build/release/reference, curves, bench, grade.

The instructor-side commands that train or evaluate with the reference answers (``course reference``,
``curves``, ``bench``, ``go2 train|eval|lessons``) turn the switch ``RLKIT_REFERENCE_ANSWERS`` on for their
process and the workers it starts (see :mod:`rlkit.resolve`); without the answer key they fail and say so.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

from rlkit.trainers import TRAINERS


def _reference_answers(func: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    """``func`` run with the switch on: what it trains or evaluates without a function takes the answer key's."""
    import functools

    @functools.wraps(func)
    def run(args: argparse.Namespace) -> int:
        from rlkit.resolve import use_reference_answers

        with use_reference_answers():
            return func(args)

    return run


def _doctor(args: argparse.Namespace) -> int:
    from rlkit.doctor import run_doctor

    return run_doctor()


def _course_build(args: argparse.Namespace) -> int:
    from rlkit.course.build import build
    from rlkit.course.notebook import REPO_ROOT, NotebookError

    try:  # the README's stated times (its course table) are rendered and checked with the notebooks'
        report = build(check=args.check, texts=[REPO_ROOT / "README.md"], refresh=not args.check)
    except NotebookError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    for problem in report.problems:
        print(f"error: {problem}", file=sys.stderr)
    if args.check:
        if not report.problems:
            print("notebooks/ is up to date with solutions/ and holds no solution text; every stated time "
                  "matches data/timings.json.")
    else:
        for path in report.written:
            print(f"wrote {path}")
        if not report.written:
            print("notebooks/ already up to date.")
    return 1 if report.problems else 0


def _course_release(args: argparse.Namespace) -> int:
    from rlkit.course.release import release

    try:
        files = release(Path(args.out))
    except FileExistsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(f"wrote the student bundle to {args.out} ({len(files)} files). Students run: python3 bootstrap.py lab")
    return 0


def _course_reference(args: argparse.Namespace) -> int:
    from rlkit.grading.reference import make_reference

    for path in make_reference(args.assignment, budget=args.budget):
        print(f"wrote {path}")
    return 0


def _course_time(args: argparse.Namespace) -> int:
    from rlkit.course.timing import time_course

    try:
        failures = time_course(args.notebooks, args.budget, cell_timeout=args.cell_timeout)
    except KeyError as exc:
        print(f"error: {exc.args[0] if exc.args else exc}", file=sys.stderr)
        return 2
    if not failures:
        print("recorded in data/timings.json; now run `rlkit course build` to restate the times from it.")
    return 1 if failures else 0


def _grade_collect(out: Path) -> int:
    """`rlkit grade collect DIR/`: grades.csv and the class summary from the results on disk."""
    from rlkit.grading.summary import collect, load_records

    try:
        written = collect(out)
    except FileNotFoundError as exc:
        print(f"error: {exc.args[0] if exc.args else exc}", file=sys.stderr)
        return 2
    print(f"collected {len(load_records(out))} students from {out}: wrote " + ", ".join(p.name for p in written))
    return 0


def _grade(args: argparse.Namespace) -> int:
    from rlkit.grading.batch import parse_shard
    from rlkit.grading.runner import GradeOptions, grade_all

    if args.assignment == "collect":  # `rlkit grade collect DIR/`
        if args.out and Path(args.out) != Path(args.submissions):
            print("error: rlkit grade collect takes the results folder once: rlkit grade collect DIR/",
                  file=sys.stderr)
            return 2
        return _grade_collect(Path(args.submissions))
    if not args.out:
        print("error: rlkit grade needs --out DIR/ (where results, grades.csv and summary.html go)", file=sys.stderr)
        return 2
    try:
        shard = parse_shard(args.shard) if args.shard is not None else None
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    options = GradeOptions(budget=args.budget, jobs=args.jobs, cell_timeout_s=args.cell_timeout,
                           test_timeout_s=args.test_timeout, submission_timeout_s=args.submission_timeout,
                           memory_mb=args.memory_mb, force=args.force, seed=args.seed)
    submissions = Path(args.submissions)
    try:
        t0 = time.monotonic()
        print(f"grading {args.assignment} from {submissions} into {args.out} (budget {args.budget}, -j {args.jobs}"
              + (f", shard {shard}" if shard else "") + ")")
        records = grade_all(args.assignment, submissions, Path(args.out), options, shard=shard)
    except (FileNotFoundError, KeyError) as exc:
        print(f"error: {exc.args[0] if exc.args else exc}", file=sys.stderr)
        return 2
    graded = sum(1 for r in records if r["status"] not in ("grader_error",))
    where = "" if shard else f"; see {Path(args.out) / 'grades.csv'} and {Path(args.out) / 'summary.html'}"
    print(f"done: {graded}/{len(records)} submissions graded in {time.monotonic() - t0:.0f} s{where}")
    return 0 if graded == len(records) else 1


def _parse_sets(items: list[str]) -> dict[str, object]:
    """``--set key=value`` pairs as config overrides (values parsed as Python literals where they parse)."""
    import ast

    out: dict[str, object] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"error: --set expects key=value, got {item!r}")
        try:
            out[key.strip()] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            out[key.strip()] = value
    return out


def curves_overrides(args: argparse.Namespace) -> dict[str, object]:
    """The config overrides an ``rlkit curves`` command line asks for: its ``--set`` pairs and actor options."""
    overrides = _parse_sets(args.set)
    for field in ("actors", "engine", "address"):  # the off-policy trainers' actor processes (D4PG's K actors)
        if getattr(args, field) is not None:
            overrides[field] = getattr(args, field)
    return overrides


def _curves(args: argparse.Namespace) -> int:
    from rlkit.curves import CheckpointMismatchError, make_curves

    overrides = curves_overrides(args)
    try:
        make_curves(args.algo, args.env_id, args.seeds, jobs=args.jobs, variant=args.variant, log_dir=args.log_dir,
                    checkpoint_dir=args.checkpoint_dir, **overrides)
    except (KeyError, TypeError, ConnectionError, CheckpointMismatchError) as exc:  # a bad name or field, a Ray address
        # that does not answer, a checkpoint dir of another run
        print(f"error: {exc.args[0] if exc.args else exc}", file=sys.stderr)
        return 2
    return 0


def _bench(args: argparse.Namespace) -> int:
    from rlkit import bench

    if args.what == "ppo-vs-sb3":
        from rlkit.onpolicy.presets import preset

        bench.ppo_vs_sb3(args.env_id or "HalfCheetah-v5", steps=args.steps or 100_000, rounds=args.rounds,
                         config=preset("ppo", args.env_id or "HalfCheetah-v5"))
    if args.what == "ddpg-vs-sb3":
        bench.ddpg_vs_sb3(updates=args.steps or 1_000, rounds=args.rounds, threads=args.threads)
    if args.what == "go2":
        bench.go2_throughput(num_envs=args.num_envs, steps=args.steps or 51_200, rounds=args.rounds)
    if args.what == "go2-ppo":
        bench.go2_training(steps=args.steps or 307_200, rounds=args.rounds)
    if args.what == "actors":
        bench.actors_scaling(args.env_id or "Pendulum-v1", seconds=args.seconds, train_steps=args.steps or 6_000)
    if args.what == "time-to-return":
        bench.time_to_return(args.env_id or "HalfCheetah-v5", target=args.target, seeds=tuple(args.seeds),
                             max_steps=args.steps or 300_000)
    return 0


def _go2_train(args: argparse.Namespace) -> int:
    from rlkit.checkpoint import CheckpointError
    from rlkit.locomotion import train_go2_reference

    try:
        train_go2_reference(args.commands, args.reward, name=args.name, steps=args.steps, seeds=args.seeds,
                            eval_every=args.eval_every, checkpoint_dir=args.checkpoint_dir,
                            reward_changes={k: float(v) for k, v in _parse_sets(args.weight).items()},
                            init_checkpoint=args.init_checkpoint, init_note=args.init_note)
    except (KeyError, ValueError, CheckpointError) as exc:  # e.g. an --init-checkpoint that is not there
        print(f"error: {exc.args[0] if exc.args else exc}", file=sys.stderr)
        return 2
    return 0


def _go2_eval(args: argparse.Namespace) -> int:
    from rlkit.locomotion import evaluate_saved_policy

    try:
        evaluate_saved_policy(args.path, args.commands, seconds=args.seconds, seeds=args.seeds)
    except (FileNotFoundError, ValueError, KeyError) as exc:
        print(f"error: {exc.args[0] if exc.args else exc}", file=sys.stderr)
        return 2
    return 0


def _go2_lessons(args: argparse.Namespace) -> int:
    from rlkit.locomotion import train_lessons_reference

    try:
        train_lessons_reference(args.lessons, steps=args.steps, seed=args.seed)
    except KeyError as exc:
        print(f"error: {exc.args[0] if exc.args else exc}", file=sys.stderr)
        return 2
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rlkit", description="The rlkit deep-RL course kit.")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("doctor", help="check versions, MuJoCo physics, offscreen rendering and torch threads")
    p.set_defaults(func=_doctor)

    course = sub.add_parser("course", help="build, release and make reference data for the course")
    csub = course.add_subparsers(dest="course_command", required=True)
    p = csub.add_parser("build", help="write notebooks/ (student versions) from solutions/")
    p.add_argument("--check", action="store_true", help="fail if notebooks/ is stale or holds solution text")
    p.set_defaults(func=_course_build)
    p = csub.add_parser("time", help="run the solution notebooks (as nbval does) and record their wall times, per "
                        "notebook and per section, in data/timings.json")
    p.add_argument("notebooks", nargs="*", metavar="NOTEBOOK", help="e.g. 03_ppo or 03 (default: every notebook)")
    p.add_argument("--budget", nargs="+", default=["smoke", "grade", "full"],
                   choices=("smoke", "grade", "full", "graded"),
                   help="the budgets to time, one run each (default: the three budgets); 'graded' times grading the "
                        "solution as one submission (rlkit grade -j 1, training checks included)")
    p.add_argument("--cell-timeout", type=float, default=None, help="seconds per cell (default: none)")
    p.set_defaults(func=_course_time)
    p = csub.add_parser("release", help="write the student bundle")
    p.add_argument("out", help="an empty or new folder")
    p.set_defaults(func=_course_release)
    p = csub.add_parser("reference", help="regenerate data/ reference curves by grading the solutions")
    p.add_argument("assignment")
    p.add_argument("--budget", default="full")
    p.set_defaults(func=_reference_answers(_course_reference))

    p = sub.add_parser("curves", help="train a preset over seeds and write its reference curve to data/")
    p.add_argument("algo", choices=sorted(TRAINERS))
    p.add_argument("env_id", help="e.g. HalfCheetah-v5 (see rlkit.onpolicy.presets, rlkit.offpolicy.presets)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("-j", "--jobs", type=int, default=1, help="seeds trained in parallel processes")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config field")
    p.add_argument("--variant", default=None, help="a name for a run with --set overrides (an ablation's arm): "
                   "written to curves/ALGO-VARIANT_ENV.csv instead of the preset's curve")
    p.add_argument("--log-dir", default=None, help="write each seed's rows as it trains to "
                   "LOG_DIR/seed<N>/progress.csv (to watch a long run; the curve is written at the end)")
    p.add_argument("--checkpoint-dir", default=None, help="checkpoint each seed to CHECKPOINT_DIR/seed<N> (every "
                   "checkpoint_every env steps); the same command again resumes each seed where it stopped")
    p.add_argument("--actors", type=int, default=None, help="ddpg/td3/d4pg: actor processes collecting while the "
                   "learner learns (config field actors; 0: none)")
    p.add_argument("--engine", choices=("process", "ray"), default=None, help="where the actors run (ray: pip "
                   "install 'rlkit[ray]')")
    p.add_argument("--address", default=None, help="--engine ray: a running cluster's host:port (from `ray start "
                   "--head`; default: a local Ray)")
    p.set_defaults(func=_reference_answers(_curves))

    p = sub.add_parser("bench", help="throughput benchmarks, printed as ratios within one run")
    p.add_argument("what", choices=("ppo-vs-sb3", "ddpg-vs-sb3", "go2", "go2-ppo", "actors", "time-to-return"))
    p.add_argument("--env-id", default=None, help="ppo-vs-sb3, time-to-return: default HalfCheetah-v5; actors: "
                   "Pendulum-v1")
    p.add_argument("--target", type=float, default=3000.0, help="time-to-return: the evaluation return to reach")
    p.add_argument("--seeds", type=int, nargs="+", default=[0], help="time-to-return: training seeds (each "
                   "trains both contenders)")
    p.add_argument("--seconds", type=float, default=5.0, help="actors: seconds of collection per actor count")
    p.add_argument("--num-envs", type=int, default=256, help="go2: robots stepped together")
    p.add_argument("--steps", type=int, default=None, help="env steps per round and contender "
                   "(default 100,000; go2: 51,200 per variant; go2-ppo: 307,200; ddpg-vs-sb3: gradient steps, "
                   "default 1,000; actors: env steps of each D4PG run, default 6,000; time-to-return: the most env "
                   "steps per run, default 300,000)")
    p.add_argument("--threads", type=int, default=1, help="ddpg-vs-sb3: torch threads of both contenders")
    p.add_argument("--rounds", type=int, default=3, help="alternating rounds (medians are reported)")
    p.set_defaults(func=_reference_answers(_bench))

    go2 = sub.add_parser("go2", help="train the Go2 walking policies shipped in data/go2")
    gsub = go2.add_subparsers(dest="go2_command", required=True)
    p = gsub.add_parser("train", help="train PPO on a command preset; write its curve and policy to data/go2/")
    p.add_argument("--commands", default="joystick", help="a Go2 command preset: forward, joystick, omni, x, y, yaw")
    p.add_argument("--reward", default="legged_gym", help="a reward preset: legged_gym, playground, minimal")
    p.add_argument("--name", default=None, help="files data/go2/<name>_curve.csv and <name>_policy.npz "
                   "(default: the command preset)")
    p.add_argument("--weight", action="append", default=[], metavar="TERM=W",
                   help="change one term's weight of the reward preset (0 removes it)")
    p.add_argument("--steps", type=int, default=20_000_000)
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--eval-every", type=int, default=1_000_000)
    p.add_argument("--checkpoint-dir", default=None, help="save every 1M steps here; rerun to resume")
    p.add_argument("--init-checkpoint", default=None, help="start from this checkpoint of an earlier run (a "
                   "curriculum stage: same nets, normalizers and history, this run's reward); needs --checkpoint-dir")
    p.add_argument("--init-note", default="", help="how the --init-checkpoint was made (goes to the provenance)")
    p.set_defaults(func=_reference_answers(_go2_train))
    p = gsub.add_parser("eval", help="evaluate a saved Go2 policy on 12 deterministic robots")
    p.add_argument("path", help="e.g. data/go2/joystick_policy.npz")
    p.add_argument("--commands", default="joystick", help="forward or joystick evaluation commands")
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--seeds", type=int, nargs="+", default=[0], help="start-state noise seeds: 12 trials each")
    p.set_defaults(func=_reference_answers(_go2_eval))
    p = gsub.add_parser("lessons", help="train the reward-hacking lessons; write data/go2/lessons.csv")
    p.add_argument("--lessons", nargs="+", default=None, help="default: all of rlkit.locomotion.LESSONS")
    p.add_argument("--steps", type=int, default=2_000_000)
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_reference_answers(_go2_lessons))

    p = sub.add_parser("grade", help="autograde a folder of submissions (or `rlkit grade collect DIR/`)",
                       usage="rlkit grade ASSIGNMENT SUBMISSIONS/ --out DIR/ [--shard K/N] [options]\n"
                             "       rlkit grade collect DIR/",
                       description="Grade every submission (or the K-th of N shards of the students, for a "
                       "batch system sharing DIR/), or, with `collect`, write DIR/grades.csv and the class "
                       "summary (summary_*.csv, summary.html) from the results on disk.")
    p.add_argument("assignment", help="e.g. 01_spinning_up_concepts; or collect")
    p.add_argument("submissions", help="folder with one notebook or one folder per student (collect: DIR/)")
    p.add_argument("--out", default=None, help="results folder (results JSON + feedback per student, grades.csv, "
                   "summary.html)")
    p.add_argument("--shard", default=None, metavar="K/N", help="grade only the K-th of N slices of the students "
                   "(a hash of the student id, stable across machines); then `rlkit grade collect DIR/`")
    p.add_argument("-j", "--jobs", type=int, default=1, help="submissions graded in parallel")
    p.add_argument("--budget", default="grade", choices=("smoke", "grade", "full"))
    p.add_argument("--cell-timeout", type=float, default=300.0, help="seconds per notebook cell")
    p.add_argument("--test-timeout", type=float, default=120.0, help="seconds per check (training checks "
                   "may set their own)")
    p.add_argument("--submission-timeout", type=float, default=1800.0, help="seconds per submission in all")
    p.add_argument("--memory-mb", type=int, default=6000, help="memory cap of each kernel")
    p.add_argument("--seed", type=int, default=None, help="the grader's seed for hidden inputs (default: fresh)")
    p.add_argument("--force", action="store_true", help="regrade submissions that are already graded")
    p.set_defaults(func=_grade)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `rlkit` console command."""
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
