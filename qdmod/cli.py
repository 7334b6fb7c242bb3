"""The ``qdmod`` command.

Exit status: 0 on success; 2 for a usage error (an argument the parser refuses: an
unknown option, a value of the wrong type, a missing required option); 1 for an error
while the command runs (a ``QdmodError``, ``ValueError``, ``OSError``: a run folder that
does not verify, a locked or non-empty ``--out``, a missing optional dependency); 130
after Ctrl-C. ``qdmod audit`` keeps its own statuses: 0 if every robot walks, 1 if one
does not, 2 on any error (as ``grep``: found, not found, trouble).
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

import qdmod
from qdmod.checks import int_argument, positive_int_argument
from qdmod.cores import add_workers_option, check_workers_option
from qdmod.errors import (
    MissingDependencyError,
    MissingRunFolderError,
    QdmodError,
    RunFolderError,
)
from qdmod.evaluation.cluster import connect_scheduler
from qdmod.paper.bench_command import add_bench_command, run_bench
from qdmod.robots.engines import ENGINES
from qdmod.run.arguments import MAX_EVALUATIONS
from qdmod.run.lock import LOCK_NAME, check_unlocked, empty_run_dir
from qdmod.run.summary import finish_lines, ignore_foreign_teardown, interrupted_line
from qdmod.strategies.registry import available_strategies
from qdmod.task import AUDITABLE, REPLAYABLE, Task
from qdmod.tasks import available_tasks, task_capabilities, task_spec

if TYPE_CHECKING:  # imported only when --rerun asks for it (rerun-sdk is optional)
    from qdmod.viewer import RerunLogger

#: The exit status of a usage error (argparse's).
USAGE_ERROR = 2
#: The exit status of an error raised while a command runs.
RUNTIME_ERROR = 1
#: The exit status of ``qdmod audit`` for an error (its 1 means a robot does not walk).
AUDIT_ERROR = 2

#: ``qdmod run`` options that set task parameters: option (its ``dest``) -> the
#: parameter names it may set; it sets the first one the task takes (``--dim`` is the
#: sphere's ``dim`` and the arm's ``dof``), and an option left unset sets none.
TASK_OPTIONS: dict[str, tuple[str, ...]] = {
    "dim": ("dim", "dof"),
    "terrain": ("terrain",),
    "sim_seconds": ("sim_seconds",),
    "warmup_seconds": ("warmup_seconds",),
    "samples": ("samples",),
    "engine": ("engine",),
}


def _task_names() -> list[str]:
    """The ``--task`` choices: every registered task name and alias."""
    return sorted({n for name, aliases in available_tasks().items() for n in (name, *aliases)})


def _registered_tasks() -> str:
    """The registered tasks, as ``qdmod run`` lists them when ``--task`` is missing."""
    return ", ".join(name + (f" (alias {', '.join(aliases)})" if aliases else "")
                     for name, aliases in sorted(available_tasks().items()))


def task_from_args(args: argparse.Namespace) -> Task:
    """The task of ``qdmod run``, made by :func:`qdmod.tasks.make`.

    It is made with the options the task takes (:data:`TASK_OPTIONS`) over the task's
    own defaults for the strategy (:attr:`qdmod.Task.strategy_params`: the robot tasks
    give each strategy the paper's operator parameters).
    """
    spec = task_spec(args.task)
    accepted = spec.parameters()
    if getattr(args, "samples", None) is not None and "samples" not in accepted:
        raise ValueError(f"--samples: task {spec.name!r} takes no samples (only a task "
                         "whose evaluation is several simulations does, e.g. locomotion)")
    if getattr(args, "engine", None) is not None and "engine" not in accepted:
        raise ValueError(f"--engine: task {spec.name!r} has no physics engine (only a "
                         "simulated task does, e.g. locomotion)")
    params = spec.strategy_defaults(args.strategy)
    for option, names in TASK_OPTIONS.items():
        value = getattr(args, option, None)
        name = next((n for n in names if n in accepted), None)
        if value is not None and name is not None:
            params[name] = value
    return qdmod.tasks.make(spec.name, **params)


_positive_int = positive_int_argument
_non_negative_int = int_argument(0)


def _evaluations(text: str) -> int:
    """An argparse type: a budget, a positive integer up to :data:`MAX_EVALUATIONS`."""
    value = _positive_int(text)
    if value > MAX_EVALUATIONS:
        raise argparse.ArgumentTypeError(
            f"expected at most {MAX_EVALUATIONS} evaluations (2**53, so that every "
            f"individual id stays exact), got {value}")
    return value


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number of seconds >= 0, "
                                         f"got {text.strip()}")
    return value


def _path(text: str) -> Path:
    """An argparse type: a non-empty path ("" would silently mean the current directory)."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"expected a path, got {text!r}")
    if "\0" in text:
        raise argparse.ArgumentTypeError(f"expected a path, got {text!r} (a NUL character)")
    return Path(text)


def _out_dir(text: str) -> Path:
    """An argparse type: a directory to write to, that is not an existing file."""
    path = _path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} exists and is not a directory")
    return path


def _address(text: str) -> str:
    """An argparse type: an IP address to listen on (``127.0.0.1``, ``0.0.0.0``, ``::``)."""
    import ipaddress

    try:
        return str(ipaddress.ip_address(text.strip()))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an IP address such as 127.0.0.1 or "
                                         f"0.0.0.0, got {text!r}") from None


def _strategy_name(text: str) -> str:
    known = available_strategies()
    names = set(known) | {alias for aliases in known.values() for alias in aliases}
    if text.strip().lower().replace("_", "-") not in names:
        valid = ", ".join(sorted(names))
        raise argparse.ArgumentTypeError(f"unknown strategy {text!r} (valid: {valid})")
    return text


def _one_line(text: str) -> str:
    """``text`` with newlines and other unprintable characters escaped.

    An error message then stays on one line whatever the argument that caused it.
    """
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


class _HelpFormatter(argparse.HelpFormatter):
    """Help that ends each option's line with its default, ``(default: 20000)``.

    Not for an option without one (None: chosen at run time, such as a strategy's own
    batch size, which the help then says; a flag's False; an empty list), nor when the
    help already says what the default is.
    """

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        if "default" in text or default is None or default is False \
                or default is argparse.SUPPRESS or (not action.option_strings and
                                                    action.nargs not in ("?", "*")):
            return text
        if isinstance(default, list | tuple | set | dict | str) and not default:
            return text
        return f"{text} (default: %(default)s)"


#: argparse's message for missing required options (then their names, comma-separated).
_REQUIRED = "the following arguments are required: "


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line, not a usage block.

    ``required_hints`` maps a required option to a function saying what it may be; a
    missing one is named with it (``--task`` with the registered tasks).
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", _HelpFormatter)  # sub-commands' too
        super().__init__(*args, **kwargs)
        self.required_hints: dict[str, Callable[[], str]] = {}

    def error(self, message: str) -> NoReturn:
        if message.startswith(_REQUIRED):
            for name in message[len(_REQUIRED):].split(", "):
                if name in self.required_hints:
                    message += f"; {name} is {self.required_hints[name]()}"
        self.exit(USAGE_ERROR,
                  f"{self.prog}: error: {_one_line(message)} (see '{self.prog} --help')\n")

    def _get_values(self, action: argparse.Action, arg_strings: list[str]) -> Any:
        # argparse drops a lone "--" given as a value ("--dim=--") and hands the
        # action an empty list, unconverted and unchecked: make that an error.
        if action.nargs is None and arg_strings == ["--"]:
            name = "/".join(action.option_strings) or action.dest
            self.error(f"argument {name}: expected a value, got '--'")
        return super()._get_values(action, arg_strings)


def _add_analyse_command(commands: Any) -> argparse.ArgumentParser:
    from qdmod.analysis.report import add_analyse_command

    return add_analyse_command(commands)


def _add_optional_command(commands: Any, name: str, add: Callable[[Any], Any]) -> None:
    """Adds the sub-command ``name`` with ``add(commands)``.

    If defining it needs an optional dependency that is missing, adds a stand-in that
    takes any arguments and reports which extra to install (so the other commands work
    without it).
    """
    try:
        add(commands)
    except MissingDependencyError as exc:
        # No prefix characters: every argument, "--help" included, is the stand-in's.
        stand_in = commands.add_parser(
            name, help=f"unavailable: pip install 'qdmod[{exc.extra}]'", add_help=False,
            prefix_chars="\0")
        stand_in.add_argument("arguments", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
        stand_in.set_defaults(missing_dependency=exc)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``qdmod`` command."""
    parser = _Parser(
        prog="qdmod", description="Quality-diversity runs and analysis."
    )
    parser.add_argument("--version", action="version", version=f"qdmod {qdmod.__version__}")
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run", help="run a strategy on a task and save the results")
    run.add_argument("--strategy", type=_strategy_name, default="map-elites",
                     help="map-elites (qdsa), nsga2 (mofd), ga (sofo) or a plugin")
    run.add_argument("--task", choices=_task_names(), required=True,
                     help="a registered task (qdmod.tasks.register_task or the "
                          "qdmod.tasks entry points); locomotion and surrogate get the "
                          "paper's parameters for the strategy")
    if isinstance(run, _Parser):
        run.required_hints["--task"] = \
            lambda: f"one of the registered tasks: {_registered_tasks()}"
    run.add_argument("--dim", type=_positive_int, default=None,
                     help="sphere dimension (default 100) or arm degrees of freedom (20)")
    run.add_argument("--terrain", choices=("flat", "wall", "ripple"), default="flat",
                     help="terrain of the locomotion task")
    run.add_argument("--engine", choices=ENGINES, default=None,
                     help="physics engine of the locomotion task: pybullet (the default, the "
                          "paper's) or mujoco (pip install 'qdmod[mujoco]'; fidelity not "
                          "yet studied)")
    run.add_argument("--sim-seconds", type=_seconds, default=20.0,
                     help="measured simulation time of the locomotion task (s)")
    run.add_argument("--warmup-seconds", type=_seconds, default=2.0,
                     help="warm-up before measuring (s)")
    run.add_argument("--samples", type=_positive_int, default=None, metavar="K",
                     help="locomotion: simulate each robot from K starts (the nominal one "
                          "and K-1 moved by 1 mm, turned by up to 1 mrad) and record the "
                          "median (default 1, the paper's protocol)")
    run.add_argument("--evaluations", type=_evaluations, default=20_000,
                     help="the budget: evaluations in total (the last batch may go past "
                          "it)")
    run.add_argument("--batch-size", type=_positive_int, default=None,
                     help="individuals evaluated per batch (default: the strategy's, 200 "
                          "for the built-in ones)")
    run.add_argument("--init-size", type=_positive_int, default=None,
                     help="size of the random initial population (default: the "
                          "strategy's: 1000 for map-elites, 200 for nsga2 and ga)")
    run.add_argument("--seed", type=_non_negative_int, default=None,
                     help="random seed; the same seed repeats the run exactly (default: "
                          "a fresh one, recorded in OUT/config.json)")
    add_workers_option(run, "local worker processes", scheduler=True)
    run.add_argument("--scheduler", default=None, metavar="ADDRESS",
                     help="evaluate on an existing Dask cluster, e.g. tcp://127.0.0.1:8786")
    run.add_argument("--out", type=_out_dir, required=True,
                     help="output directory: new or empty (see --overwrite); while the "
                          "run goes on, OUT/run.lock keeps other runs and resumes out")
    run.add_argument("--overwrite", action="store_true",
                     help="empty a non-empty --out first (a finished or abandoned run): "
                          "without it, a non-empty --out is an error")
    run.add_argument("--no-progress", action="store_true",
                     help="hide the progress bar (it is drawn only when stderr is a "
                          "terminal)")
    run.add_argument("--no-lineage", action="store_true",
                     help="do not record the lineage (OUT/lineage.sqlite)")
    run.add_argument("--checkpoint-every", type=_positive_int, default=10, metavar="K",
                     help="write OUT/checkpoint.npz every K batches and at the end "
                          "(continue with `qdmod resume OUT`)")
    run.add_argument("--rerun", action="store_true",
                     help="show the run live in a new Rerun viewer (needs a display)")
    run.add_argument("--rerun-save", type=_path, default=None, metavar="PATH",
                     help="save the Rerun recording to PATH (with any --rerun flag the "
                          "default is OUT/recording.rrd)")
    run.add_argument("--rerun-connect", default=None, metavar="URL",
                     help="stream the run to a running Rerun viewer, e.g. "
                          "rerun+http://127.0.0.1:9876/proxy")
    run.add_argument("--rerun-bind", type=_address, default="127.0.0.1", metavar="ADDRESS",
                     help="address the viewer of --rerun listens on (default 127.0.0.1: "
                          "this machine only; 0.0.0.0: every interface)")
    resume = commands.add_parser(
        "resume", help="continue a run from its checkpoint (a run stopped before its "
                       "first checkpoint starts again from its config.json)")
    resume.add_argument("run_dir", type=_path, help="the run's --out directory")
    resume.add_argument("--evaluations", type=_evaluations, default=None,
                        help="new total budget (default: the run's own)")
    add_workers_option(resume, "local worker processes (the results do not depend on "
                               "them)", scheduler=True)
    resume.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="continue on the Dask cluster at ADDRESS (tcp://HOST:PORT)")
    resume.add_argument("--no-progress", action="store_true",
                        help="hide the progress bar (it is drawn only when stderr is a "
                             "terminal)")
    resume.add_argument("--trust-checkpoint", action="store_true",
                        help="load a checkpoint that holds a pickle (qdmod 0.1's "
                             "checkpoint.pkl, or a strategy that opted in to "
                             "pickled_state); unpickling can run any code, so only for "
                             "run folders you wrote")
    _add_optional_command(commands, "analyse", _add_analyse_command)
    _add_optional_command(commands, "bench", add_bench_command)
    replay = commands.add_parser(
        "replay", help="render a recorded robot's evaluation as a GIF or PNG frames")
    replay.add_argument("source", type=_path,
                        help="a run directory (robot task) or a morphology JSON file")
    replay.add_argument("--id", type=_non_negative_int, default=None,
                        help="individual to replay (default: the best of the final population)")
    replay.add_argument("--out", type=_path, default=None,
                        help="OUT.gif or a directory of PNG frames "
                             "(default: SOURCE/replay-ID.gif)")
    replay.add_argument("--terrain", choices=("flat", "wall", "ripple"), default=None,
                        help="override the run's terrain")
    replay.add_argument("--fps", type=_positive_int, default=15,
                        help="frames per second of simulated time")
    replay.add_argument("--width", type=_positive_int, default=480,
                        help="frame width in pixels")
    replay.add_argument("--height", type=_positive_int, default=360,
                        help="frame height in pixels")
    audit = commands.add_parser(
        "audit", help="check that a robot run's best robots walk, not exploit the simulator",
        description="Replays a robot run's best robots under the physics the run used, from "
                    "starts 1 mm apart and along finer numerics, and prints one verdict per "
                    "robot: walks, chaotic, lucky start, numerics-sensitive or exploit "
                    "(with --engine, engine-specific too); "
                    "exit status 0 if every robot walks, 1 if one does not, 2 on an error.")
    audit.add_argument("run_dir", type=_path, help="a run directory of the robot task")
    audit.add_argument("--top", type=_positive_int, default=10,
                       help="audit the best TOP robots of the final population (default 10)")
    audit.add_argument("--id", type=_non_negative_int, action="append", default=None,
                       dest="ids", help="audit this individual instead (repeatable)")
    add_workers_option(audit, "robots audited at once, one process each")
    audit.add_argument("--engine", choices=(*ENGINES, "other"), default=None,
                       help="also audit every robot in this engine (other: the one the run "
                            "did not use), with its default settings: a robot that walks "
                            "in the run's engine and not there is engine-specific")
    audit.add_argument("--out", type=_path, default=None,
                       help="write the table as CSV (default: RUN_DIR/audit.csv, "
                            "RUN_DIR/audit-ENGINE.csv with --engine)")
    reevaluate = commands.add_parser(
        "reevaluate", help="re-simulate a robot run's elites from fresh starts: the "
                           "corrected archive",
        description="Simulates each elite of a robot run from N fresh starts 1 mm apart "
                    "under the run's physics and writes RUN_DIR/reevaluation.csv and "
                    "reevaluation.json: each elite's median and spread, the corrected "
                    "QD-score and best fitness, and the fraction of elites whose median "
                    "is within 10 % (or 2 cm) of what they recorded.")
    reevaluate.add_argument("run_dir", type=_path, help="a run directory of the robot task")
    reevaluate.add_argument("--samples", type=_positive_int, default=5, metavar="N",
                            help="fresh starts per elite (default 5)")
    reevaluate.add_argument("--top", type=_positive_int, default=None, metavar="K",
                            help="only the K best recorded elites (default: all)")
    reevaluate.add_argument("--seed", type=_non_negative_int, default=0,
                            help="which fresh starts (default 0)")
    add_workers_option(reevaluate, "elites simulated at once, one process each")
    view = commands.add_parser("view", help="open a run's Rerun recording in the viewer")
    view.add_argument("run_dir", type=_path,
                      help="a run directory (its recording.rrd) or an .rrd file")
    view.add_argument("--web", action="store_true",
                      help="serve the web viewer instead of opening the native one")
    view.add_argument("--bind", type=_address, default="127.0.0.1", metavar="ADDRESS",
                      help="address the viewer listens on (default 127.0.0.1: this "
                           "machine only; 0.0.0.0: every interface, to view from another "
                           "machine)")
    return parser


def _rerun_logger(args: argparse.Namespace) -> RerunLogger | None:
    """The RerunLogger that the --rerun flags ask for, or None."""
    if not (args.rerun or args.rerun_save or args.rerun_connect):
        return None
    from qdmod.viewer import RECORDING_NAME, NoDisplayError, RerunLogger, display_problem

    if args.rerun and (problem := display_problem()) is not None:
        raise NoDisplayError(f"--rerun needs a display for the native Rerun viewer: "
                             f"{problem}; give --rerun-save {args.out / RECORDING_NAME} "
                             f"instead and open it with 'qdmod view {args.out} --web'")
    return RerunLogger(spawn=args.rerun, connect=args.rerun_connect,
                       save=args.rerun_save or args.out / RECORDING_NAME,
                       bind=args.rerun_bind)


def _show_progress(args: argparse.Namespace) -> bool:
    """Whether ``qdmod run`` / ``resume`` draw the progress bar.

    Only on a terminal: the bar is redrawn in place (carriage returns) on stderr, which in a
    pipe or a log file is one more line of noise per redraw. ``--no-progress`` hides it
    on a terminal too.
    """
    if args.no_progress:
        return False
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):  # replaced by an object without one, or closed
        return False


def _holds_files(directory: Path) -> bool:
    """Whether ``directory`` exists and holds anything but a lock file."""
    return directory.is_dir() and any(e.name != LOCK_NAME for e in directory.iterdir())


def _run(args: argparse.Namespace) -> int:
    if not args.overwrite and _holds_files(args.out):
        check_unlocked(args.out)  # a run still going there: the error names it
        print(f"qdmod run: error: {_one_line(f'--out {args.out} is not empty')} (give "
              f"--overwrite to replace what is in it, or continue a run there with "
              f"'qdmod resume {_one_line(str(args.out))}')", file=sys.stderr)
        return RUNTIME_ERROR
    task = task_from_args(args)
    logger = _rerun_logger(args)
    client = connect_scheduler(args.scheduler)
    try:
        return _optimise(args, task, logger, client)
    finally:
        if client is not None:
            client.close()


def _optimise(args: argparse.Namespace, task: Task, logger: RerunLogger | None,
              client: Any) -> int:
    """Runs, saves and summarises one ``qdmod run`` (``client``: a Dask client or None)."""
    params = {
        name: value
        for name, value in (("batch_size", args.batch_size), ("init_size", args.init_size))
        if value is not None
    }
    with qdmod.Optimizer(
        strategy=args.strategy,
        task=task,
        seed=args.seed,
        workers=args.workers,
        executor=client,
        strategy_params=params,
        run_dir=args.out,
        lineage=not args.no_lineage,
        callbacks=[] if logger is None else [logger],
        checkpoint_every=args.checkpoint_every,
    ) as opt:
        if args.overwrite:  # holding the folder's lock, before the run writes to it
            empty_run_dir(args.out)
        try:
            result = opt.run(args.evaluations, progress=_show_progress(args))
        finally:
            if logger is not None:
                logger.close()
        out = result.save(args.out)
    print("\n".join(finish_lines(result, task, out, "ran",
                                 _best_note(result, task, args.workers))))
    return 0


def _best_note(result: Any, task: Task, workers: int) -> str:
    """The robot task's best robot's median over fresh starts, for the finish line."""
    from qdmod.run.summary import best_row

    best = best_row(result.population)
    if AUDITABLE not in task.capabilities or best is None or "genome" not in best:
        return ""
    from qdmod.robots.reevaluate import fresh_note

    return fresh_note(task, best["genome"], workers)


def _resume(args: argparse.Namespace) -> int:
    client = connect_scheduler(args.scheduler)
    try:
        with qdmod.Optimizer.resume(args.run_dir, workers=args.workers, executor=client,
                                    trust_checkpoint=args.trust_checkpoint) as opt:
            budget = args.evaluations or opt.budget
            if budget is None:
                raise ValueError(f"{args.run_dir}: give --evaluations, the checkpoint "
                                 "records no budget")
            result = opt.run(budget, progress=_show_progress(args))
            out = result.save(args.run_dir)
            task = opt.task
    finally:
        if client is not None:
            client.close()
    print("\n".join(finish_lines(result, task, out, "resumed",
                                 _best_note(result, task, args.workers))))
    return 0


def _replay(args: argparse.Namespace) -> int:
    from qdmod.analysis.runs import load_run
    from qdmod.errors import MorphologyError
    from qdmod.robots.encoding import from_json
    from qdmod.robots.physics import physics_of_task
    from qdmod.robots.replay import render_frames, save_frames

    task_config: dict[str, Any] = {}
    physics = None
    if args.source.is_dir():
        run = load_run(args.source)
        task_config = dict(run.config.get("task") or {})
        if REPLAYABLE not in task_capabilities(task_config):
            raise ValueError(f"{args.source} is a run of task {task_config.get('name')!r}, "
                             "whose individuals cannot be replayed (a robot task's can)")
        if run.lineage is None:
            raise ValueError(f"{args.source} has no lineage.sqlite to take the genome from")
        ident = args.id
        if ident is None:
            ident = _best_id(run.population, args.source / "population.csv")
        try:
            genome_text = run.lineage.individual(ident, genomes=True)["genome"]
        except KeyError:
            raise ValueError(f"--id {ident}: no such individual in the lineage of "
                             f"{args.source}") from None
        if genome_text is None:
            raise ValueError(f"the lineage of {args.source} holds no genomes")
        label = f"replay-{ident}"
        default_out = args.source / f"{label}.gif"
        physics = physics_of_task(task_config)
        where = f"the genome of individual {ident} in {run.lineage.path}"
    else:
        if not args.source.exists():
            raise MissingRunFolderError(f"no run folder or morphology file {args.source}")
        try:
            genome_text = args.source.read_text()
        except (OSError, UnicodeDecodeError) as exc:
            reason = getattr(exc, "strerror", None) or str(exc)
            raise ValueError(f"{args.source} cannot be read as a morphology JSON file: "
                             f"{reason}") from None
        default_out = args.source.with_suffix(".gif")
        where = str(args.source)
    try:
        morphology = from_json(genome_text)
    except MorphologyError as exc:
        raise MorphologyError(f"{where}: {exc}") from None
    frames, result = render_frames(
        morphology,
        terrain=args.terrain or task_config.get("terrain", "flat"),
        sim_seconds=task_config.get("sim_seconds", 20.0),
        warmup_seconds=task_config.get("warmup_seconds", 2.0),
        fps=args.fps, width=args.width, height=args.height,
        terrain_params=task_config.get("terrain_params") or None, physics=physics,
    )
    out = save_frames(frames, args.out or default_out, fps=args.fps)
    print(f"{len(frames)} frames, status {result.status}, fitness {result.fitness:.4g} m "
          f"-> {out}")
    return 0


def _best_id(population: Any, path: Path) -> int:
    """The id of the fittest row of a run's final population (read from ``path``).

    Raises
    ------
    ValueError
        If there is no population, or it has no id and fitness to choose by; the
        message names ``path``.
    """
    if population is None:
        raise ValueError(f"{path.parent} has no population.csv to take the best robot from: "
                         "give --id")
    if "id" not in population or "fitness" not in population:
        raise RunFolderError(f"{path} lacks the column(s) id and fitness to take the best "
                             "robot by: give --id")
    import numpy as np
    import pandas as pd

    fitness = pd.to_numeric(population["fitness"], errors="coerce").to_numpy(dtype=float,
                                                                          copy=True)
    ids = pd.to_numeric(population["id"], errors="coerce").to_numpy(dtype=float)
    fitness[np.isnan(ids)] = np.nan
    if np.isnan(fitness).all():
        raise RunFolderError(f"{path} holds no robot with a fitness: give --id")
    return int(ids[int(np.nanargmax(fitness))])


#: Columns of ``qdmod audit``'s table: (header, row key, format).
AUDIT_COLUMNS = (("id", "id", "{:d}"), ("recorded m", "recorded", "{:.4f}"),
                 ("replayed m", "fitness", "{:.4f}"), ("median m", "median_fitness", "{:.4f}"),
                 ("spread m", "spread", "{:.4f}"), ("strict m", "strict_fitness", "{:.4f}"),
                 ("still mm", "still_fitness", "{:.1f}"),
                 ("overlap mm", "penetration_mm", "{:.1f}"),
                 ("limit+ rad", "joint_excess_rad", "{:.3f}"), ("verdict", "verdict", "{}"))
#: The columns a cross-engine audit adds before the verdict.
CROSS_ENGINE_COLUMNS = (("other m", "other_median_fitness", "{:.4f}"),
                        ("ratio", "engine_ratio", "{:.2f}"))


def _audit_cell(row: dict[str, Any], key: str, fmt: str) -> str:
    value = row[key]
    if key == "still_fitness":
        value = 1e3 * value
    if key == "verdict" and row.get("why"):
        value = f"{value} ({row['why']})"
    try:
        return fmt.format(value)
    except (TypeError, ValueError):
        return str(value)


def _audit(args: argparse.Namespace) -> int:
    from qdmod.analysis.runs import load_run, run_physics
    from qdmod.robots.audit import (
        AUDIT_STARTS,
        CHAOS_TOLERANCE,
        FITNESS_FLOOR,
        FITNESS_TOLERANCE,
        JOINT_TOLERANCE,
        PENETRATION_TOLERANCE,
        STILL_SECONDS,
        STILL_TOLERANCE,
        audit_run,
        ladder,
    )

    run = load_run(args.run_dir)
    physics = run_physics(run)
    run.close()
    if physics is None:
        raise ValueError(f"{args.run_dir} is not a run of an auditable task (one whose "
                         "fitness is a physics simulation, such as the robot task)")
    from qdmod.robots.engines import default_settings, engine_of_settings, other_engine

    own = engine_of_settings(physics)
    other = None
    if args.engine is not None:
        other = other_engine(own) if args.engine == "other" else args.engine
        other = None if other == own else other
    tolerance = f"{100 * FITNESS_TOLERANCE:.0f} % or {100 * FITNESS_FLOOR:.0f} cm"
    print(f"{args.run_dir}: physics {physics.describe()}")
    print(f"checks: still < {1e3 * STILL_TOLERANCE:.0f} mm in {STILL_SECONDS:.0f} s with "
          f"amplitudes 0; overlap <= {1e3 * PENETRATION_TOLERANCE:.0f} mm; joints within "
          f"{JOINT_TOLERANCE} rad of the limit; {AUDIT_STARTS} starts 1 mm apart: chaotic if "
          f"they spread by more than {100 * CHAOS_TOLERANCE:.0f} % of their median, a lucky "
          f"start if the recorded fitness is not within {tolerance} of it; numerics-"
          f"sensitive if the median moves by more than that along "
          f"{', '.join(label for label, _ in ladder(physics))}; only 'walks' is trusted")
    columns: tuple[tuple[str, str, str], ...] = AUDIT_COLUMNS
    if other is not None:
        from qdmod.robots.cross_engine import ratio_band

        low, high = ratio_band(other)
        print(f"cross-engine: each robot audited again in {other} "
              f"({default_settings(other).describe()}); a robot that walks here is "
              f"engine-specific unless it walks there too, with a median {low:.3g} to "
              f"{high:.3g} times this one's")
        columns = (*AUDIT_COLUMNS[:-1], *CROSS_ENGINE_COLUMNS, AUDIT_COLUMNS[-1])
    widths = [max(len(h), 10) for h, _, _ in columns]
    print("  ".join(h.rjust(w) for (h, _, _), w in zip(columns, widths, strict=True)))

    def show(row: dict[str, Any]) -> None:
        cells = [_audit_cell(row, key, fmt) for _, key, fmt in columns]
        print("  ".join(c.rjust(w) for c, w in zip(cells, widths, strict=True)), flush=True)

    table = audit_run(args.run_dir, top=args.top, ids=args.ids, on_robot=show,
                      workers=args.workers, engine=other)
    out = args.out or args.run_dir / ("audit.csv" if other is None else
                                      f"audit-{other}.csv")
    table.to_csv(out, index=False)
    counts = table["verdict"].value_counts()
    walks = int(counts.get("walks", 0))
    others = ", ".join(f"{int(counts[v])} {v}" for v in counts.index if v != "walks")
    print(f"{walks} of {len(table)} robots walk (trusted){'; ' + others if others else ''}"
          f" -> {out}")
    return 0 if walks == len(table) else 1


def _reevaluate(args: argparse.Namespace) -> int:
    from qdmod.robots.reevaluate import reevaluate_run

    done = reevaluate_run(args.run_dir, samples=args.samples, top=args.top,
                          workers=args.workers, seed=args.seed)
    table, summary_file = done.save(args.run_dir)
    summary = done.summary()
    print(f"{summary['elites']} elites of {args.run_dir}, each from {args.samples} fresh "
          f"starts: QD-score {summary['recorded_qd_score']:.4g} recorded, "
          f"{summary['corrected_qd_score']:.4g} corrected; best fitness "
          f"{summary['recorded_best_fitness']:.4g} m recorded (its median "
          f"{summary['recorded_best_median']:.4g} m), {summary['corrected_best_fitness']:.4g}"
          f" m corrected (individual {summary['corrected_best_id']}); "
          f"{100 * summary['reproduced_fraction']:.0f} % of elites reproduce their "
          f"recorded fitness within 10 % or 2 cm"
          + (f"; {summary['unstable']} unstable" if summary["unstable"] else ""))
    print(f"-> {table}, {summary_file}")
    return 0


def _one_line_warning(message: Warning | str, category: type[Warning], filename: str,
                      lineno: int, file: Any = None, line: str | None = None) -> None:
    """``warnings.showwarning`` for the command line: ``qdmod: warning: ...``."""
    print(f"qdmod: warning: {_one_line(str(message))}", file=sys.stderr)


def _output_closed() -> bool:
    """Whether the reader of stdout or stderr has gone away (``qdmod ... | head``).

    A pipe's write end polls as an error once its read end is closed; a
    ``BrokenPipeError`` of anything else (a worker's connection) is then told apart.
    """
    import select

    try:
        poller = select.poll()
        for stream in (sys.stdout, sys.stderr):
            poller.register(stream.fileno(), select.POLLOUT)
        return any(events & (select.POLLERR | select.POLLHUP) for _, events in poller.poll(0))
    except (AttributeError, OSError, ValueError):  # no real file descriptors (captured)
        return False


def _discard_stdout() -> None:
    """Points stdout at the null device, so that what is left in its buffer is dropped.

    The interpreter flushes stdout as it exits; into the closed pipe, that would print
    an ``Exception ignored ... BrokenPipeError`` after the quiet exit.
    """
    import os

    try:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, sys.stdout.fileno())
        os.close(null)
    except (AttributeError, OSError, ValueError):
        pass


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``qdmod`` command; returns the exit status.

    A reader of the output that goes away (``qdmod ... | head``) ends the command
    quietly: no error line, no traceback, exit status 1 (2 for ``qdmod audit``).
    """
    command = None
    try:
        try:
            parser = build_parser()
            args = parser.parse_args(argv)  # --help writes to stdout
            check_workers_option(args)
            command = args.command
            shown, warnings.showwarning = warnings.showwarning, _one_line_warning
            try:
                return _command(parser, args)
            finally:
                warnings.showwarning = shown
        finally:
            sys.stdout.flush()  # into a closed pipe it fails here, not as Python exits
    except BrokenPipeError:
        _discard_stdout()
        return AUDIT_ERROR if command == "audit" else RUNTIME_ERROR


def reported_as_error(exc: BaseException) -> bool:
    """Whether ``qdmod`` reports ``exc`` as one ``qdmod: error:`` line (exit 1).

    Every :class:`~qdmod.errors.QdmodError` (what qdmod says about its inputs, files,
    installation and call order); an argument error (``ValueError``, ``TypeError``:
    :mod:`qdmod.checks` and the libraries' own checks of what they are given); and an
    operating-system error (a file that cannot be read or written, a full disk, a lost
    connection to a worker: the machine's problem, not the program's). Anything else
    (``RuntimeError``, ``KeyError``, ``AttributeError``, ...) is a bug and keeps its
    traceback: qdmod raises no such built-in error for a problem it can name.
    """
    return isinstance(exc, (QdmodError, ValueError, TypeError, OSError))


def _command(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    """Runs the parsed command; the exit status."""
    try:
        missing = getattr(args, "missing_dependency", None)
        if missing is not None:
            raise missing
        if args.command == "run":
            return _run(args)
        if args.command == "analyse":
            from qdmod.analysis.report import run_analyse

            return run_analyse(args)
        if args.command == "bench":
            return run_bench(args)
        if args.command == "replay":
            return _replay(args)
        if args.command == "audit":
            return _audit(args)
        if args.command == "resume":
            return _resume(args)
        if args.command == "reevaluate":
            return _reevaluate(args)
        if args.command == "view":
            from qdmod.viewer import open_viewer

            return open_viewer(args.run_dir, web=args.web, bind=args.bind)
    except (QdmodError, ValueError, TypeError, OSError) as exc:
        if isinstance(exc, BrokenPipeError) and _output_closed():
            raise  # the reader went away: main ends quietly
        if not reported_as_error(exc):
            raise  # a bug, not a problem with what the command was given: the traceback
        print(f"qdmod: error: {_one_line(str(exc))}", file=sys.stderr)
        return AUDIT_ERROR if args.command == "audit" else RUNTIME_ERROR
    except KeyboardInterrupt:
        folder = getattr(args, "out", None) if args.command == "run" else \
            getattr(args, "run_dir", None) if args.command == "resume" else None
        print("qdmod: interrupted" if folder is None else interrupted_line(folder),
              file=sys.stderr)
        sys.unraisablehook = ignore_foreign_teardown
        return 130
    parser.error(f"unknown command {args.command!r}")
    return USAGE_ERROR


if __name__ == "__main__":
    sys.exit(main())
