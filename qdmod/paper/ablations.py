"""The original framework's defects, as named ablations of the paper suite.

qdmod fixes every defect of the framework the paper used (``shared/DESIGN.md``, "Known
defects of the original framework"). Those that can be switched back on one by one, to
see which of the paper's findings depend on them, are ablations here:
``qdmod bench paper --ablation NAME``. They are off by default and never on in a run
that does not ask for them by name.

* Defects of the *search* change one strategy's runs through a strategy parameter:
  ``stale-diversity`` (MOFD).
* Defects of the *physics* change every robot run through its
  :class:`~qdmod.robots.physics.Physics`: ``contact-erp-zero``, ``base-friction``,
  ``original-solver`` and ``original-spacing`` (the body's geometry: a servo's base
  shortened so that a Rect attached through a servo sits 0.143 m from its parent Rect,
  as in the original, where qdmod's boxes end to end give 0.177 m). The surrogate task
  has no physics, so a suite on it refuses them.

Not switchable: the original's built-in box overlaps (its servo's moving box centred
0.02 m behind the hinge, inside the base; ``original-spacing`` gives its spacing with
boxes that do not interpenetrate, which every pair of modules colliding requires), its
axis-aligned overlap tests and wrongly composed rotations (which modules a genome
realises and where); joint limits only on the targets and the heightfield rebuilt on
every reset are not replayed either.
:data:`qdmod.robots.physics.LEGACY_PHYSICS` is *qdmod 0.1's* settings (20 solver
iterations, each link skipping its parent's collisions, PyBullet's per-step servo gain),
not the original framework's, and replays none of its defects.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from qdmod.robots.modules import ORIGINAL_SERVO_BASE_LENGTH


@dataclass(frozen=True)
class Ablation:
    """One defect of the original framework, switched on by a strategy or physics setting.

    Attributes
    ----------
    name : str
        The name ``--ablation`` takes.
    strategy : str or None
        The registered strategy it changes (the others' runs are untouched); None: every
        strategy's runs (a physics defect).
    params : Mapping
        Strategy parameters that switch the defect on.
    defect : str
        What the original framework did, and what qdmod does instead.
    physics : Mapping
        :class:`~qdmod.robots.physics.Physics` fields that switch the defect on, over
        the default physics.
    """

    name: str
    strategy: str | None
    params: Mapping[str, Any] = field(default_factory=dict)
    defect: str = ""
    physics: Mapping[str, Any] = field(default_factory=dict)

    @property
    def changes(self) -> str:
        """Whose runs it changes, for the report: a strategy's label or "every run"."""
        from qdmod.paper.scales import PAPER_STRATEGIES

        if self.strategy is None:
            return "every run"
        return PAPER_STRATEGIES.get(self.strategy, self.strategy)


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
    "contact-erp-zero": Ablation(
        name="contact-erp-zero",
        strategy=None,
        physics={"contact_erp": 0.0},
        defect="contact ERP 0: contact penetration is never corrected, so robots sink "
               "into the terrain (qdmod: PyBullet's 0.08 of the penetration per step)",
    ),
    "base-friction": Ablation(
        name="base-friction",
        strategy=None,
        physics={"base_friction": 0.5},
        defect="the root module's lateral friction left at PyBullet's 0.5 (qdmod: 0.9 on "
               "every link, the root included)",
    ),
    "original-solver": Ablation(
        name="original-solver",
        strategy=None,
        physics={"solver_iterations": 50, "cone_friction": True},
        defect="50 solver iterations with cone friction (qdmod: 200 iterations with two "
               "friction directions; the ablation keeps qdmod's friction anchors and "
               "rolling friction)",
    ),
    "original-spacing": Ablation(
        name="original-spacing",
        strategy=None,
        physics={"servo_base_length": ORIGINAL_SERVO_BASE_LENGTH},
        defect="a Rect attached through a servo 0.143 m from its parent Rect's centre, "
               "legs about a fifth shorter (qdmod: boxes end to end, 0.177 m; the "
               "ablation shortens the servo's base box to 0.021 m, its mass kept, and "
               "does not replay the original's overlapping boxes)",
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


def ablated_physics(ablations: Iterable[Ablation]) -> dict[str, Any] | None:
    """The default robot physics with the physics ablations switched on, or None.

    A :meth:`~qdmod.robots.physics.Physics.config`; None if no ablation is a physics one.

    Raises
    ------
    ValueError
        Two ablations set the same physics field differently.
    """
    fields: dict[str, Any] = {}
    for ablation in ablations:
        for name, value in ablation.physics.items():
            if name in fields and fields[name] != value:
                raise ValueError(f"ablations disagree on the physics setting {name!r}")
            fields[name] = value
    if not fields:
        return None
    from dataclasses import replace

    from qdmod.robots.physics import DEFAULT_PHYSICS

    return replace(DEFAULT_PHYSICS, **fields).config()
