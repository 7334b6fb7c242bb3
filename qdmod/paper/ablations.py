"""The original framework's defects that change the search, as named ablations.

qdmod fixes every defect of the framework the paper used (``shared/DESIGN.md``, "Known
defects of the original framework"). Those that change the *search* rather than the
robot can be switched back on, one by one, to see which of the paper's findings depend
on them: ``qdmod bench paper --ablation NAME``. They are off by default and never on in
a run that does not ask for them by name.

The other defects change the robot, not the search, and are not ablations here: contact
ERP 0, base-link friction 0.5, joint limits only on the targets and the heightfield
rebuilt on every reset are physics (replayable as a whole with
:data:`qdmod.robots.physics.LEGACY_PHYSICS`); axis-aligned overlap tests and wrongly
composed rotations change which modules a genome realises and where, i.e. the robot
task's genotype-to-phenotype map, which every strategy shares.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Ablation:
    """One defect of the original framework, switched on through a strategy parameter.

    Attributes
    ----------
    name : str
        The name ``--ablation`` takes.
    strategy : str
        The registered strategy it changes; the others' runs are untouched.
    params : Mapping
        Strategy parameters that switch the defect on.
    defect : str
        What the original framework did, and what qdmod does instead.
    """

    name: str
    strategy: str
    params: Mapping[str, Any] = field(default_factory=dict)
    defect: str = ""


#: The ablations, by name.
ABLATIONS: dict[str, Ablation] = {
    "stale-diversity": Ablation(
        name="stale-diversity",
        strategy="nsga2",
        params={"stale_diversity": True},
        defect="MOFD's diversity values appended to stale ones: each individual keeps the "
               "diversity computed when it was born, against the population of that "
               "generation (qdmod recomputes it over parents and offspring at every "
               "survival)",
    ),
}


def get_ablations(names: Iterable[str]) -> tuple[Ablation, ...]:
    """The ablations called ``names``, in name order, each once.

    Raises
    ------
    ValueError
        A name is not in :data:`ABLATIONS`; the message lists the valid ones.
    """
    names = sorted(set(names))
    unknown = [n for n in names if n not in ABLATIONS]
    if unknown:
        raise ValueError(f"unknown ablation(s) {', '.join(map(repr, unknown))} "
                         f"(valid: {', '.join(ABLATIONS)})")
    return tuple(ABLATIONS[n] for n in names)


def ablated_params(strategy: str, params: Mapping[str, Any],
                   ablations: Iterable[Ablation]) -> dict[str, Any]:
    """``params`` of a ``strategy`` run with the ablations that change it switched on."""
    out = dict(params)
    for ablation in ablations:
        if ablation.strategy == strategy:
            out.update(ablation.params)
    return out
