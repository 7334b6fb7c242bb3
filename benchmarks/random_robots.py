"""Random robot morphologies for the robot benchmarks: random growth to a given size."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from qdmod.robots.controller import BOUNDS, PARAMETERS, WaveController
from qdmod.robots.geometry import realise
from qdmod.robots.morphology import Module, Morphology


def random_tree(rng: np.random.Generator, size: int,
                kinds: list[str] | None = None) -> Morphology:
    """A morphology grown at random to ``size`` modules.

    Each non-root module is of random kind (unless ``kinds`` fixes them), random
    rotation and, for a servo, random controller, attached at a random free site.

    Parameters
    ----------
    rng : numpy.random.Generator
        The source of randomness.
    size : int
        Number of modules, the root included.
    kinds : list of str, optional
        The kinds ("rect" or "servo") of the ``size - 1`` non-root modules, in order of
        attachment; by default each is a servo with probability 0.5.

    Returns
    -------
    Morphology
        The grown tree (its realisation may drop overlapping modules).
    """
    morphology = Morphology()
    if kinds is None:
        kinds = ["servo" if rng.random() < 0.5 else "rect" for _ in range(size - 1)]
    for kind in kinds:
        sites = morphology.sites()
        site = sites[rng.integers(len(sites))]
        controller = None
        if kind == "servo":
            controller = WaveController(*[rng.uniform(*BOUNDS[n]) for n in PARAMETERS])
        site.parent.children[site.face] = Module(kind, int(rng.integers(4)), controller)
    return morphology


def realised_robot(rng: np.random.Generator, modules: int, servos: int,
                   attempts: int = 50) -> Morphology:
    """A random robot whose realisation has exactly ``modules`` modules, ``servos`` servos.

    The non-root modules' kinds are shuffled; each is added at a random free site, of
    random rotation and (servos) random controller, and kept only if it is realised;
    a module that finds no place in ``attempts`` tries restarts the robot.

    Parameters
    ----------
    rng : numpy.random.Generator
        The source of randomness.
    modules, servos : int
        Realised module count (the root included) and how many of them are servos.

    Returns
    -------
    Morphology
    """
    if not 0 <= servos < modules:
        raise ValueError(f"need 0 <= servos < modules, got {servos} servos of {modules}")
    while True:
        kinds = ["servo"] * servos + ["rect"] * (modules - 1 - servos)
        rng.shuffle(kinds)
        morphology = Morphology()
        for kind in kinds:
            for _ in range(attempts):
                sites = morphology.sites()
                site = sites[rng.integers(len(sites))]
                controller = None
                if kind == "servo":
                    controller = WaveController(*[rng.uniform(*BOUNDS[n]) for n in PARAMETERS])
                site.parent.children[site.face] = Module(kind, int(rng.integers(4)), controller)
                if not realise(morphology).unrealised:
                    break
                del site.parent.children[site.face]
            else:
                break
        else:
            return morphology


def ten_five(rng: np.random.Generator) -> Morphology:
    """A random robot that realises 10 modules, 5 of them servos.

    See :func:`realised_robot`.

    Parameters
    ----------
    rng : numpy.random.Generator
        The source of randomness.

    Returns
    -------
    Morphology
    """
    return realised_robot(rng, 10, 5)


def _case(modules: int, servos: int) -> tuple[str, Callable[[np.random.Generator], Morphology]]:
    return (f"{modules} modules, {servos} servo{'s' if servos != 1 else ''} (realised)",
            lambda rng: realised_robot(rng, modules, servos))


#: The robot cases of the evaluation-cost benchmark, by *realised* module and servo
#: counts: key "modules/servos" -> (label, maker).
CASES: dict[str, tuple[str, Callable[[np.random.Generator], Morphology]]] = {
    key: _case(*map(int, key.split("/"))) for key in ("2/1", "5/2", "10/5", "20/10")
}
#: The case the physics-step target applies to.
TARGET_CASE = "10/5"
def case_robots(cases: list[str], robots: int, seed: int) -> dict[str, list[Morphology]]:
    """``robots`` random morphologies of each case, the same whichever cases are asked.

    Parameters
    ----------
    cases : list of str
        Keys of :data:`CASES`.
    robots : int
        Morphologies per case.
    seed : int
        Seed; each case draws from its own stream ``[seed, index of the case]``.

    Returns
    -------
    dict
        Case label -> morphologies, in the order of :data:`CASES`.
    """
    unknown = sorted(set(cases) - set(CASES))
    if unknown:
        raise ValueError(f"unknown robot cases {unknown} (valid: {', '.join(CASES)})")
    out = {}
    for index, (case, (label, make)) in enumerate(CASES.items()):
        if case in cases:
            rng = np.random.default_rng([seed, index])
            out[label] = [make(rng) for _ in range(robots)]
    return out
