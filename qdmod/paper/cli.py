"""``qdmod bench paper``: runs the paper's experiments at one scale and writes the report.

Resumable: re-running the same command skips finished runs, resumes interrupted ones
from their checkpoints and rewrites the report. A run that fails is reported and the
others go on; the exit status is then 1.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import sys
import time
from pathlib import Path
from typing import Any

from qdmod.checks import positive_int_argument
from qdmod.cores import add_workers_option
from qdmod.evaluation.cluster import connect_scheduler
from qdmod.paper.ablations import ABLATIONS, get_ablations
from qdmod.paper.plan import EXPERIMENTS, plan
from qdmod.paper.scales import SCALES, get_scale
from qdmod.paper.task_params import ROBOT_TASK, SURROGATE_TASK

#: Records the scale an output directory was run at.
SUITE_FILE = "suite.json"
#: ``--task`` choices -> the task name their runs record.
TASK_CHOICES = {"robot": ROBOT_TASK, "surrogate": SURROGATE_TASK}


def _experiments(text: str) -> tuple[str, ...]:
    names = tuple(name.strip() for name in text.split(",") if name.strip())
    unknown = [n for n in names if n not in EXPERIMENTS]
    if unknown or not names:
        raise argparse.ArgumentTypeError(
            f"unknown experiment(s) {', '.join(map(repr, unknown)) or repr(text)} "
            f"(valid: {', '.join(EXPERIMENTS)})")
    return names


def _ablations(text: str) -> tuple[str, ...]:
    try:
        return tuple(a.name for a in get_ablations(
            name.strip() for name in text.split(",") if name.strip()))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_paper_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``qdmod bench paper``."""
    parser.add_argument("--scale", choices=tuple(SCALES), default="smoke",
                        help="smoke (minutes, CI), small (hours on a laptop), medium (a "
                             "cluster) or paper (the paper's budgets, for a cluster)")
    parser.add_argument("--out", type=Path, required=True,
                        help="output directory: runs/, report.md, figures")
    parser.add_argument("--experiments", type=_experiments, default=None,
                        help=f"comma-separated subset of {','.join(EXPERIMENTS)} (default: "
                             "all; on the surrogate all but transfer)")
    parser.add_argument("--task", choices=tuple(TASK_CHOICES), default="robot",
                        help="robot: the PyBullet robot task; surrogate: its cheap formula "
                             "(qdmod.robots.SurrogateLocomotion), to study the search and "
                             "the genealogy at the paper's budget, never the physics")
    parser.add_argument("--repetitions", type=positive_int_argument, default=None, metavar="N",
                        help="performance runs per strategy (default: the scale's); the "
                             "runs are the scale's first N, keys and seeds unchanged")
    parser.add_argument("--ablation", type=_ablations, default=(), metavar="NAME[,NAME]",
                        help="switch on defects of the original framework "
                             f"({', '.join(ABLATIONS)}; default: none), in the runs of the "
                             "strategy each changes (a physics defect: every run)")
    parser.add_argument("--runs-from", type=Path, default=None, metavar="BASE",
                        help="with --ablation: link the finished runs of the unablated "
                             "suite at BASE that the ablations leave unchanged instead of "
                             "running them again")
    add_workers_option(parser, "local worker processes evaluating each run's batches",
                       scheduler=True)
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="evaluate on the Dask cluster at ADDRESS (tcp://HOST:PORT)")
    parser.add_argument("--report-only", action="store_true",
                        help="write the report from the finished runs, run nothing")
    parser.add_argument("--formats", default="png,pdf",
                        help="figure formats, comma-separated (default png,pdf)")


def _check_suite(out: Path, scale: str, running: bool = True,
                 task: str = ROBOT_TASK, ablations: tuple[str, ...] = ()) -> dict[str, Any]:
    """The output directory's record (scale, task, ablations, physics, commands, wall time).

    Refuses to mix scales, tasks or ablations, or to add runs under other robot physics
    settings than the directory's. A record without physics settings is from qdmod 0.1,
    whose physics was :data:`~qdmod.robots.physics.LEGACY_PHYSICS`; one without a task is
    of the robot task, one without ablations has none.
    """
    from qdmod.robots.physics import DEFAULT_PHYSICS, Physics

    path = out / SUITE_FILE
    if path.is_file():
        record: dict[str, Any] = json.loads(path.read_text())
        if record.get("scale") != scale:
            raise ValueError(f"{out} holds a run of the suite at scale "
                             f"{record.get('scale')!r}; use another --out for scale {scale!r}")
        if record.get("task", ROBOT_TASK) != task:
            raise ValueError(f"{out} holds runs of the task {record.get('task', ROBOT_TASK)!r}"
                             f"; use another --out for the task {task!r}")
        if tuple(record.get("ablations", ())) != tuple(ablations):
            held = ", ".join(record.get("ablations", ())) or "none"
            raise ValueError(f"{out} holds runs with the ablations {held}; use another "
                             f"--out for the ablations {', '.join(ablations) or 'none'}")
        recorded = Physics.from_config(record.get("physics"))
        if running and recorded != DEFAULT_PHYSICS:
            raise ValueError(f"{out} holds runs simulated under other physics settings "
                             f"({recorded.describe()}) than this qdmod's "
                             f"({DEFAULT_PHYSICS.describe()}); use another --out")
        return record
    out.mkdir(parents=True, exist_ok=True)
    record = {"scale": scale, "task": task, "ablations": list(ablations),
              "physics": DEFAULT_PHYSICS.config(),
              "commands": [], "wall_seconds": 0.0}
    path.write_text(json.dumps(record, indent=2) + "\n")
    return record


def _share_runs(out: Path, base: Path, scale: Any, experiments: tuple[str, ...], task: str,
                specs: list[Any]) -> None:
    """``--runs-from``: links the runs of ``base`` that ``specs`` leave unchanged.

    It first checks that ``base`` is the same suite without ablations.
    """
    from qdmod.paper.runner import share_unchanged_runs

    if not specs or not specs[0].ablations:
        raise ValueError("--runs-from shares runs with an unablated suite: give --ablation")
    if not (base / SUITE_FILE).is_file():
        raise ValueError(f"--runs-from {base}: no {SUITE_FILE} there; it must be the "
                         "output directory of the same suite without --ablation")
    _check_suite(base, scale.name, task=task)  # same scale, task, physics; no ablations
    linked = share_unchanged_runs(out, base, specs, plan(scale, experiments, task))
    if linked:
        print(f"linked {len(linked)} finished run(s) the ablations leave unchanged from "
              f"{base}")


def run_paper(args: argparse.Namespace) -> int:
    """Runs (or resumes) every planned run, then writes the report; the exit status."""
    from qdmod.paper.finished import FINISHED_DIR
    from qdmod.paper.report import write_report
    from qdmod.paper.runner import execute, restore_finished

    if args.workers < 1:
        raise ValueError(f"--workers must be a positive integer, got {args.workers}")
    scale = get_scale(args.scale)
    if getattr(args, "repetitions", None):
        scale = dataclasses.replace(scale, repetitions=args.repetitions)
    task = TASK_CHOICES[getattr(args, "task", "robot")]
    ablations = tuple(getattr(args, "ablation", ()))
    experiments = args.experiments or tuple(
        e for e in EXPERIMENTS if not (task == SURROGATE_TASK and e == "transfer"))
    specs = plan(scale, experiments, task, ablations)
    record = _check_suite(args.out, scale.name, running=not args.report_only, task=task,
                          ablations=ablations)
    base = getattr(args, "runs_from", None)
    if base is not None and not args.report_only:
        _share_runs(args.out, base, scale, experiments, task, specs)
    formats = tuple(f.strip() for f in args.formats.split(",") if f.strip())
    start = time.perf_counter()
    failed = []
    restored = restore_finished(args.out, specs)
    if restored:
        print(f"unpacked {len(restored)} finished run(s) from {args.out / FINISHED_DIR}")
    if not args.report_only:
        client = connect_scheduler(args.scheduler)
        try:
            for i, spec in enumerate(specs, 1):
                try:
                    done = execute(spec, args.out, workers=args.workers, executor=client,
                                   check_top=scale.check_top)
                except (ValueError, TypeError, OSError, RuntimeError) as exc:
                    failed.append(spec.key)
                    print(f"[{i}/{len(specs)}] {spec.key}: FAILED: {exc}", file=sys.stderr)
                    continue
                print(f"[{i}/{len(specs)}] {spec.key}: {done['status']}, "
                      f"{done['evaluations']} evaluations, best fitness "
                      f"{done['best_fitness']:.4g}, {done['seconds']:.0f} s", flush=True)
        finally:
            if client is not None:
                client.close()
    command = ("qdmod " + shlex.join(sys.argv[1:]) if sys.argv[1:2] == ["bench"]
               else f"qdmod bench paper --scale {scale.name} --out {args.out}")
    if not args.report_only:
        record["commands"] = [*record.get("commands", []), command]
        record["wall_seconds"] = record.get("wall_seconds", 0.0) + time.perf_counter() - start
        (args.out / SUITE_FILE).write_text(json.dumps(record, indent=2) + "\n")
    report = write_report(args.out, scale, specs, commands=record.get("commands") or [command],
                          wall_seconds=record.get("wall_seconds", 0.0), formats=formats)
    print(f"report: {report}")
    if failed:
        print(f"{len(failed)} run(s) failed: {', '.join(failed)}; re-run the same command "
              "to retry them", file=sys.stderr)
        return 1
    return 0
