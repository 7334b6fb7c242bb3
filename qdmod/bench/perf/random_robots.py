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


def ten_five(rng: np.random.Generator) -> Morphology:
    """A random 10-module robot whose realisation has exactly 5 Rects and 5 servos.

    Parameters
    ----------
    rng : numpy.random.Generator
        The source of randomness.

    Returns
    -------
    Morphology
        The first grown tree whose realised counts are (5, 5).
    """
    while True:
        kinds = ["servo"] * 5 + ["rect"] * 4
        rng.shuffle(kinds)
        morphology = random_tree(rng, 10, kinds)
        if realise(morphology).counts == (5, 5):
            return morphology


#: The robot cases of the evaluation-cost benchmark: key -> (label, maker).
CASES: dict[str, tuple[str, Callable[[np.random.Generator], Morphology]]] = {
    **{str(n): (f"{n} modules", lambda rng, n=n: random_tree(rng, n)) for n in (2, 5, 10, 20)},
    "10/5": ("10 mod / 5 servos", ten_five),
}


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
