"""The sizes the paper's experiments run at: smoke (CI), small (one laptop) and paper.

The paper's own budgets (DESIGN.md): 100 000 evaluations per run in batches of 200,
initial populations of 200 (SOFO, MOFD) and 1000 (QDSA), 20 s of simulation, 30
repetitions; transfer runs continue for half the budget; the parameter sweep tries every
pair of six morphological mutation probabilities and five controller sigmas, twice per
strategy. The smaller scales shrink every budget in proportion and keep the structure.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

#: The three strategies compared, by their registered names, with the paper's labels.
PAPER_STRATEGIES: dict[str, str] = {"ga": "SOFO", "nsga2": "MOFD", "map-elites": "QDSA"}

#: The parameter sweep's grid in the paper (Table "meta parameters").
PAPER_P_MORPH = (0.005, 0.01, 0.05, 0.1, 0.2, 0.4)
PAPER_SIGMA = (0.005, 0.01, 0.05, 0.1, 0.2)


@dataclass(frozen=True)
class Scale:
    """The budgets of one scale of the paper's experiments.

    Attributes
    ----------
    name : str
    repetitions : int
        Runs per strategy in the performance experiment.
    evaluations : int
        Evaluations per performance run.
    batch_size : int
        Individuals per batch after the first (every strategy).
    init_size : dict of str to int
        Initial population per strategy.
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
    elitism : int
        SOFO's elites kept per generation.
    """

    name: str
    repetitions: int
    evaluations: int
    batch_size: int
    init_size: dict[str, int] = field(default_factory=dict)
    sim_seconds: float = 20.0
    warmup_seconds: float = 2.0
    transfer_repetitions: int = 1
    transfer_fraction: float = 0.5
    sweep_p_morph: tuple[float, ...] = PAPER_P_MORPH
    sweep_sigma: tuple[float, ...] = PAPER_SIGMA
    sweep_repetitions: int = 2
    sweep_evaluations: int = 100_000
    elitism: int = 10

    @property
    def transfer_evaluations(self) -> int:
        """Evaluations of one transfer run."""
        return max(1, round(self.evaluations * self.transfer_fraction))

    def strategy_params(self, strategy: str, init_size: int | None = None) -> dict[str, Any]:
        """The strategy's constructor parameters at this scale."""
        params: dict[str, Any] = {"batch_size": self.batch_size,
                                  "init_size": init_size or self.init_size[strategy]}
        if strategy == "ga":
            params["elitism"] = min(self.elitism, params["init_size"])
        return params

    def to_dict(self) -> dict[str, Any]:
        """The scale as JSON-serialisable data (recorded with the results)."""
        return asdict(self)


SCALES: dict[str, Scale] = {
    "smoke": Scale(
        name="smoke", repetitions=2, evaluations=150, batch_size=25,
        init_size={"ga": 25, "nsga2": 25, "map-elites": 50},
        sim_seconds=1.0, warmup_seconds=0.5, transfer_repetitions=1,
        sweep_p_morph=(0.05, 0.4), sweep_sigma=(0.01,), sweep_repetitions=1,
        sweep_evaluations=75,
    ),
    "small": Scale(
        name="small", repetitions=5, evaluations=800, batch_size=40,
        init_size={"ga": 40, "nsga2": 40, "map-elites": 120},
        sim_seconds=8.0, warmup_seconds=2.0, transfer_repetitions=5,
        sweep_p_morph=(0.05, 0.4), sweep_sigma=(0.005, 0.05), sweep_repetitions=1,
        sweep_evaluations=400,
    ),
    "paper": Scale(
        name="paper", repetitions=30, evaluations=100_000, batch_size=200,
        init_size={"ga": 200, "nsga2": 200, "map-elites": 1000},
        sim_seconds=20.0, warmup_seconds=2.0, transfer_repetitions=30,
        sweep_repetitions=2, sweep_evaluations=100_000,
    ),
}


def get_scale(name: str) -> Scale:
    """The scale called ``name``; ``ValueError`` naming the valid ones otherwise."""
    try:
        return SCALES[name]
    except KeyError:
        raise ValueError(f"unknown scale {name!r} (valid: {', '.join(SCALES)})") from None
