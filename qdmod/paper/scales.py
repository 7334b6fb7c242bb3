"""The sizes the paper's experiments run at: smoke, small, medium and paper.

Smoke is for CI, small for one laptop, medium for a cluster, and paper is the paper's own.

The paper's own budgets (DESIGN.md): 100 000 evaluations per run in batches of 200,
initial populations of 200 (SOFO, MOFD) and 1000 (QDSA), SOFO's elitism 10, 20 s of
simulation, 30 repetitions; transfer runs continue for half the budget; the parameter
sweep tries every pair of six morphological mutation probabilities and five controller
sigmas, twice per strategy.

A smaller scale is a proportional shrink: it chooses the budget (repetitions,
evaluations, batch size) and keeps the paper's ratios, which :class:`Scale` derives
rather than lets be set:

* SOFO's elitism is 5 % of its population (10 of 200), at least one;
* SOFO's and MOFD's initial population is one batch, QDSA's five batches (1000 = 5 x 200);
* 20 + 2 s of simulation (every scale but smoke, which only checks that the parts work);
* as many generations (evaluations / batch) as the budget allows: the batch is the
  smallest at which 5 % elitism is a whole elite (20), unless the scale is big enough
  for the paper's.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

#: The three strategies compared, by their registered names, with the paper's labels.
PAPER_STRATEGIES: dict[str, str] = {"ga": "SOFO", "nsga2": "MOFD", "map-elites": "QDSA"}

#: The parameter sweep's grid in the paper (Table "meta parameters").
PAPER_P_MORPH = (0.005, 0.01, 0.05, 0.1, 0.2, 0.4)
PAPER_SIGMA = (0.005, 0.01, 0.05, 0.1, 0.2)

#: SOFO's elites kept per generation, as a fraction of its population (10 of 200).
ELITISM_FRACTION = 0.05
#: QDSA's initial population in batches (1000 of batch 200).
QDSA_INIT_BATCHES = 5
#: SOFO's and MOFD's initial population in batches (200 of batch 200).
POPULATION_INIT_BATCHES = 1


@dataclass(frozen=True)
class Scale:
    """The budgets of one scale of the paper's experiments.

    The initial populations and SOFO's elitism follow from the batch size by the
    paper's ratios (module docstring); :meth:`ratios` lists them beside the paper's.

    Attributes
    ----------
    name : str
    repetitions : int
        Runs per strategy in the performance experiment.
    evaluations : int
        Evaluations per performance run.
    batch_size : int
        Individuals per batch after the first (every strategy), and SOFO's and MOFD's
        population.
    sim_seconds, warmup_seconds : float
        Simulated time per evaluation: measured, and settling before it.
    transfer_repetitions : int
        Performance runs (the first ones) whose final populations are continued on the
        wall and ripple terrains.
    transfer_fraction : float
        Budget of a transfer run, as a fraction of ``evaluations``.
    sweep_p_morph, sweep_sigma : tuple of float
        The parameter sweep's grid.
    sweep_repetitions : int
        Runs per strategy and grid point.
    sweep_evaluations : int
        Evaluations per sweep run.
    feature_distance : float or None
        Where the transfer terrains' first feature begins (m from the start: the wall
        terrain's platform edge, the ripple's first ring), within what the scale's robots
        walk in ``sim_seconds`` (:mod:`qdmod.paper.transfer_terrains`); None: the
        terrains' default dimensions.
    check_top : int
        Best robots of each robot performance run re-evaluated from fresh starts and
        audited once the run is finished (:func:`qdmod.paper.runner.check_best_robots`).
    """

    name: str
    repetitions: int
    evaluations: int
    batch_size: int
    sim_seconds: float = 20.0
    warmup_seconds: float = 2.0
    transfer_repetitions: int = 1
    transfer_fraction: float = 0.5
    sweep_p_morph: tuple[float, ...] = PAPER_P_MORPH
    sweep_sigma: tuple[float, ...] = PAPER_SIGMA
    sweep_repetitions: int = 2
    sweep_evaluations: int = 100_000
    feature_distance: float | None = None
    check_top: int = 10

    def __post_init__(self) -> None:
        """Checks that QDSA's initial population is smaller than every run's budget."""
        smallest = min(self.evaluations, self.transfer_evaluations, self.sweep_evaluations)
        if max(self.init_size.values()) >= smallest:
            raise ValueError(f"scale {self.name!r}: QDSA's initial population "
                             f"({self.init_size['map-elites']}) must be smaller than every "
                             f"run's budget (the smallest is {smallest})")

    @property
    def init_size(self) -> dict[str, int]:
        """Initial population per strategy: one batch, QDSA five."""
        return {"ga": POPULATION_INIT_BATCHES * self.batch_size,
                "nsga2": POPULATION_INIT_BATCHES * self.batch_size,
                "map-elites": QDSA_INIT_BATCHES * self.batch_size}

    @property
    def elitism(self) -> int:
        """SOFO's elites kept per generation: 5 % of its population, at least one."""
        return max(1, round(ELITISM_FRACTION * self.batch_size))

    @property
    def generations(self) -> int:
        """Batches of a performance run (evaluations / batch)."""
        return self.evaluations // self.batch_size

    @property
    def transfer_evaluations(self) -> int:
        """Evaluations of one transfer run."""
        return max(1, round(self.evaluations * self.transfer_fraction))

    def ratios(self) -> dict[str, str]:
        """The paper's ratios at this scale, by name, as text (the report's header)."""
        return {
            "SOFO elitism / population": f"{self.elitism} / {self.init_size['ga']} = "
                                         f"{self.elitism / self.init_size['ga']:.0%}",
            "QDSA initial population / batch": f"{self.init_size['map-elites']} / "
                                               f"{self.batch_size} = {QDSA_INIT_BATCHES}",
            "QDSA initial population / evaluations":
                f"{self.init_size['map-elites'] / self.evaluations:.1%}",
            "generations (evaluations / batch)": str(self.generations),
            "simulated seconds (+ settling)": f"{self.sim_seconds:g} (+{self.warmup_seconds:g})",
        }

    def strategy_params(self, strategy: str, init_size: int | None = None) -> dict[str, Any]:
        """The strategy's constructor parameters at this scale."""
        params: dict[str, Any] = {"batch_size": self.batch_size,
                                  "init_size": init_size or self.init_size[strategy]}
        if strategy == "ga":
            params["elitism"] = min(self.elitism, params["init_size"])
        return params

    def to_dict(self) -> dict[str, Any]:
        """The scale as JSON-serialisable data, recorded with the results.

        The data include the initial populations and elitism the scale derives.
        """
        return {**asdict(self), "init_size": self.init_size, "elitism": self.elitism}


#: The scales, by name.
SCALES: dict[str, Scale] = {
    "smoke": Scale(
        name="smoke", repetitions=2, evaluations=150, batch_size=10,
        sim_seconds=1.0, warmup_seconds=0.5, transfer_repetitions=1,
        sweep_p_morph=(0.05, 0.4), sweep_sigma=(0.01,), sweep_repetitions=1,
        sweep_evaluations=75, feature_distance=0.05, check_top=2,
    ),
    "small": Scale(
        name="small", repetitions=5, evaluations=800, batch_size=20,
        transfer_repetitions=5,
        sweep_p_morph=(0.05, 0.4), sweep_sigma=(0.005, 0.05), sweep_repetitions=1,
        sweep_evaluations=400, feature_distance=0.25,
    ),
    "medium": Scale(
        name="medium", repetitions=10, evaluations=30_000, batch_size=200,
        transfer_repetitions=5,
        sweep_p_morph=(0.01, 0.1, 0.4), sweep_sigma=(0.005, 0.05), sweep_repetitions=1,
        sweep_evaluations=10_000,
    ),
    "paper": Scale(
        name="paper", repetitions=30, evaluations=100_000, batch_size=200,
        transfer_repetitions=30, sweep_repetitions=2, sweep_evaluations=100_000,
    ),
}


def get_scale(name: str) -> Scale:
    """The scale called ``name``; ``ValueError`` naming the valid ones otherwise."""
    try:
        return SCALES[name]
    except KeyError:
        raise ValueError(f"unknown scale {name!r} (valid: {', '.join(SCALES)})") from None
