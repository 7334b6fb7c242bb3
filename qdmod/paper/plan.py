"""Every run of the paper's experiments at one scale, as plain specifications.

Four experiments (the paper's sections):

* ``performance``: SOFO, MOFD and QDSA with the paper's parameters on flat ground;
* ``transfer``: the final population of each of the first performance runs continued on
  the wall and on the ripple terrain by the same strategy, and the QDSA population
  continued by SOFO and by MOFD (the paper's dagger runs);
* ``genealogy``: the stepping-stone analysis of the performance runs (no runs of its own);
* ``sweep``: morphological mutation probability x controller sigma, per strategy.

A run is identified by its ``key``, which is also its directory under ``OUT/runs/``; seeds
are derived from the key, so a run's result does not depend on which other runs exist.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from qdmod.paper.ablations import ablated_params, ablated_physics, get_ablations
from qdmod.paper.scales import PAPER_STRATEGIES, Scale
from qdmod.paper.task_params import ROBOT_TASK, SURROGATE_TASK, paper_task_params
from qdmod.paper.transfer_terrains import transfer_terrain_params

TERRAINS_TRANSFER = ("wall", "ripple")


@dataclass(frozen=True)
class RunSpec:
    """One run of an experiment.

    Attributes
    ----------
    key : str
        Unique name, e.g. ``performance/map-elites-flat-r0``; the run's directory.
    experiment : str
        ``performance``, ``transfer`` or ``sweep``.
    strategy : str
        Registered strategy name.
    terrain : str
    repetition : int
    evaluations : int
        The run's budget.
    strategy_params : dict
    task_params : dict
        Parameters of the task (:func:`qdmod.tasks.make`) besides the terrain: the
        scale's simulated times and the paper's parameters for the strategy
        (:data:`~qdmod.paper.task_params.PAPER_TASK_PARAMS`).
    source : str or None
        Key of the run whose final population this one starts from (transfer runs).
    source_strategy : str or None
        The strategy of that run.
    task : str
        :data:`ROBOT_TASK` or :data:`SURROGATE_TASK`.
    ablations : tuple of str
        The original framework's defects switched on in the suite this run belongs to
        (:mod:`qdmod.paper.ablations`); already applied to ``strategy_params``.
    """

    key: str
    experiment: str
    strategy: str
    terrain: str
    repetition: int
    evaluations: int
    strategy_params: dict[str, Any] = field(default_factory=dict)
    task_params: dict[str, Any] = field(default_factory=dict)
    source: str | None = None
    source_strategy: str | None = None
    task: str = ROBOT_TASK
    ablations: tuple[str, ...] = ()

    @property
    def seed(self) -> int:
        """A seed derived from the key alone (stable across scales' run lists)."""
        return int.from_bytes(hashlib.sha256(self.key.encode()).digest()[:4], "little")

    @property
    def label(self) -> str:
        """The paper's name of the strategy (SOFO, MOFD, QDSA)."""
        return PAPER_STRATEGIES.get(self.strategy, self.strategy)


def _task_params(scale: Scale, strategy: str, **overrides: Any) -> dict[str, Any]:
    return {"sim_seconds": scale.sim_seconds, "warmup_seconds": scale.warmup_seconds,
            **paper_task_params(strategy), **overrides}


def performance_runs(scale: Scale) -> list[RunSpec]:
    """The performance experiment: each strategy ``repetitions`` times on flat ground."""
    return [
        RunSpec(key=f"performance/{strategy}-flat-r{rep}", experiment="performance",
                strategy=strategy, terrain="flat", repetition=rep,
                evaluations=scale.evaluations,
                strategy_params=scale.strategy_params(strategy),
                task_params=_task_params(scale, strategy))
        for strategy in PAPER_STRATEGIES for rep in range(scale.repetitions)
    ]


def transfer_runs(scale: Scale) -> list[RunSpec]:
    """Transfer runs: on each new terrain, each strategy continues its own population.

    SOFO and MOFD also continue QDSA's. A MAP-Elites transfer starts from every elite of
    its source (its first batch is the whole archive); SOFO and MOFD start from their
    usual population size, filled with the source's best individuals first. The
    terrains' first feature is the scale's ``feature_distance`` from the start
    (:func:`~qdmod.paper.transfer_terrains.transfer_terrain_params`).
    """
    runs = []
    n = min(scale.transfer_repetitions, scale.repetitions)
    for terrain in TERRAINS_TRANSFER:
        sized = ({} if scale.feature_distance is None else
                 {"terrain_params": transfer_terrain_params(terrain, scale.feature_distance)})
        for rep in range(n):
            pairs = [(s, s) for s in PAPER_STRATEGIES]
            pairs += [(s, "map-elites") for s in PAPER_STRATEGIES if s != "map-elites"]
            for strategy, source in pairs:
                seeded = "" if strategy == source else f"-from-{source}"
                runs.append(RunSpec(
                    key=f"transfer/{strategy}{seeded}-{terrain}-r{rep}",
                    experiment="transfer", strategy=strategy, terrain=terrain,
                    repetition=rep, evaluations=scale.transfer_evaluations,
                    strategy_params=scale.strategy_params(strategy),
                    task_params=_task_params(scale, strategy, **sized),
                    source=f"performance/{source}-flat-r{rep}", source_strategy=source,
                ))
    return runs


def sweep_runs(scale: Scale) -> list[RunSpec]:
    """The parameter sweep: every (p_morph, sigma) pair, per strategy, on flat ground."""
    return [
        RunSpec(key=f"sweep/{strategy}-pm{p_morph:g}-s{sigma:g}-r{rep}",
                experiment="sweep", strategy=strategy, terrain="flat", repetition=rep,
                evaluations=scale.sweep_evaluations,
                strategy_params=scale.strategy_params(strategy),
                task_params=_task_params(scale, strategy, p_morph=p_morph, sigma=sigma))
        for strategy in PAPER_STRATEGIES
        for p_morph in scale.sweep_p_morph for sigma in scale.sweep_sigma
        for rep in range(scale.sweep_repetitions)
    ]


#: Experiment name -> its runs; ``genealogy`` analyses the performance runs.
EXPERIMENTS = {
    "performance": performance_runs,
    "transfer": transfer_runs,
    "genealogy": lambda scale: [],
    "sweep": sweep_runs,
}


#: The order runs are executed in: sources first, then the cheaper experiment, so that
#: a suite stopped early has as many complete experiments as possible.
EXECUTION_ORDER = ("performance", "genealogy", "sweep", "transfer")


def plan(scale: Scale, experiments: tuple[str, ...] = tuple(EXPERIMENTS),
         task: str = ROBOT_TASK, ablations: tuple[str, ...] = ()) -> list[RunSpec]:
    """Every run of ``experiments`` at ``scale`` on ``task``, in :data:`EXECUTION_ORDER`.

    The surrogate task ignores the terrain, so it has no transfer experiment. Each
    named ablation (:data:`~qdmod.paper.ablations.ABLATIONS`) switches its defect on in
    the runs of the strategy it changes (a physics defect: in every run, through the
    task's ``physics``); keys and seeds stay those of the unablated suite, so the two
    compare run for run.
    """
    switched = get_ablations(ablations)
    unknown = [e for e in experiments if e not in EXPERIMENTS]
    if unknown:
        raise ValueError(f"unknown experiment(s) {', '.join(map(repr, unknown))} "
                         f"(valid: {', '.join(EXPERIMENTS)})")
    if task not in (ROBOT_TASK, SURROGATE_TASK):
        raise ValueError(f"unknown task {task!r} (valid: {ROBOT_TASK!r}, {SURROGATE_TASK!r})")
    if task == SURROGATE_TASK and "transfer" in experiments:
        raise ValueError("the surrogate task ignores the terrain: it has no transfer "
                         "experiment (choose from performance, genealogy, sweep)")
    physics = ablated_physics(switched)
    if physics is not None and task == SURROGATE_TASK:
        names = ", ".join(a.name for a in switched if a.physics)
        raise ValueError(f"the ablation(s) {names} change the robot physics, and the "
                         "surrogate task has none: run them on the robot task")
    wanted = set(experiments)
    if "transfer" in wanted or "genealogy" in wanted:
        wanted.add("performance")
    return [dataclasses.replace(
                spec, task=task, ablations=tuple(a.name for a in switched),
                strategy_params=ablated_params(spec.strategy, spec.strategy_params, switched),
                task_params=spec.task_params if physics is None
                else {**spec.task_params, "physics": physics})
            for name in EXECUTION_ORDER if name in wanted for spec in EXPERIMENTS[name](scale)]


def all_runs(scale: Scale) -> list[RunSpec]:
    """Every run of every experiment at ``scale``."""
    return [run for runs in EXPERIMENTS.values() for run in runs(scale)]


def scales_markdown(scales: dict[str, Scale]) -> str:
    """The scales side by side, budget by budget and ratio by ratio, as a markdown table.

    The table of ``docs/reproducing-the-paper.md``.
    """
    def row(name: str, cell: Callable[[Scale], str]) -> str:
        return f"| {name} | " + " | ".join(cell(s) for s in scales.values()) + " |"

    def number(n: float) -> str:
        return f"{n:,.0f}".replace(",", " ")

    def total(s: Scale) -> str:
        runs = all_runs(s)
        evaluations = sum(r.evaluations for r in runs)
        return f"{len(runs)}, {number(evaluations)}"

    def ratio(name: str) -> Callable[[Scale], str]:
        return lambda s: s.ratios()[name]

    init = "initial population SOFO / MOFD / QDSA"
    lines = ["| | " + " | ".join(scales) + " |", "|---|" + "---|" * len(scales),
             row("repetitions", lambda s: str(s.repetitions)),
             row("evaluations per run", lambda s: number(s.evaluations)),
             row("batch size (SOFO's and MOFD's population)", lambda s: str(s.batch_size)),
             row(init, lambda s: " / ".join(str(s.init_size[k]) for k in PAPER_STRATEGIES))]
    lines += [row(name, ratio(name))
              for name in next(iter(scales.values())).ratios()]
    lines += [row("transfer runs per strategy and terrain", lambda s: str(
                  min(s.transfer_repetitions, s.repetitions))),
              row("sweep grid p_morph × sigma", lambda s: f"{len(s.sweep_p_morph)} × "
                  f"{len(s.sweep_sigma)}"),
              row("sweep runs per point, evaluations", lambda s: f"{s.sweep_repetitions}, "
                  f"{number(s.sweep_evaluations)}"),
              row("runs, evaluations in all", total)]
    return "\n".join(lines) + "\n"
