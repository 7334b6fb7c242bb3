"""Random initialisation, mutation and crossover of morphology genomes, as in the paper.

:class:`MorphologyRepresentation` implements the paper's "Encoding and Control System"
operators on :class:`~qdmod.robots.morphology.Morphology` trees. Every method takes a
``numpy.random.Generator`` (the global RNG is never used), never modifies its inputs,
and returns a tree that passes :func:`qdmod.robots.encoding.validate` with the
representation's ``max_modules`` and ``max_depth``.

Edge-case rules
---------------
* **Random init** draws a size uniformly in ``1..max_modules`` and adds random modules
  one at a time at uniformly chosen free sites (:meth:`Morphology.sites`). If no free
  site is left before the size is reached (only possible with a small ``max_depth``,
  e.g. ``max_depth=1`` allows at most 6 modules) it stops early, with the tree full.
* **Morphological mutation** (probability ``p_morph``) does exactly one operation,
  chosen uniformly among those possible for the tree: *add* (needs fewer than
  ``max_modules`` modules and a free site within ``max_depth``), *remove* and *rotate*
  (both need a non-root module). A lone root can therefore only grow; a full tree can
  only lose a branch or turn a module; when nothing is possible (a lone root with
  ``max_modules == 1`` or ``max_depth == 0``) the body is left unchanged. *Rotate*
  always picks one of the three other orientations.
* **Controller mutation** (probability ``p_ctrl``, independent of the above) adds
  ``N(0, (sigma * (upper - lower))^2)`` to every parameter of every servo and folds the
  result back into the bounds with :func:`bounce_back`.
* **Crossover** replaces a uniformly chosen non-root subtree of ``first`` with a copy
  of a uniformly chosen non-root subtree of ``second``, attached at the same face with
  its own rotation. If either parent is a lone root the child is a copy of ``first``.
* **Broken parents**: a parent that is not a valid tree (see
  :func:`~qdmod.robots.encoding.validate`; possible only for a genome given from
  outside, e.g. a seeded one whose evaluation was recorded as failed) is replaced by a
  new random tree (:meth:`MorphologyRepresentation.random_one`) before the operation,
  so a strategy that breeds from a failed individual never stops the run.
* **Limits** (applied to crossover children, and to any input already over a limit):
  first every module deeper than ``max_depth`` is removed with its subtree; then, while
  the tree has more than ``max_modules`` modules, one leaf is removed, chosen uniformly
  among the leaves that are not part of the branch received in crossover (among all
  non-root leaves when there is none). The result has exactly ``max_modules`` modules
  and, given the generator's state, is deterministic.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from qdmod.checks import check_int, check_non_negative, is_real
from qdmod.representation import ObjectRepresentation
from qdmod.robots import encoding
from qdmod.robots.controller import LOWER, UPPER, WaveController
from qdmod.robots.modules import MODULE_TYPES, SERVO
from qdmod.robots.morphology import MAX_DEPTH, MAX_MODULES, Module, Morphology

_Branch = tuple[Module, Module, str]  # (module, parent, face)

#: ``format`` of the text :meth:`MorphologyRepresentation.serialize` writes for a genome
#: that has no JSON form (not a tree at all), so the lineage still records its batch.
UNWRITABLE_FORMAT = "qdmod.unwritable-genome"


def bounce_back(values: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Reflects values at the bounds until they lie within them.

    A value ``d`` above ``upper`` becomes ``upper - d``, below ``lower`` becomes
    ``lower + d``, repeatedly for steps longer than the range (the real line is folded
    onto ``[lower, upper]``). Values already within the bounds are unchanged.

    Parameters
    ----------
    values : numpy.ndarray
        Finite values.
    lower, upper : numpy.ndarray
        Bounds, broadcastable against ``values``, with ``lower < upper``.

    Returns
    -------
    numpy.ndarray
        float64 values in ``[lower, upper]``.
    """
    values = np.asarray(values, dtype=np.float64)
    lower = np.asarray(lower, dtype=np.float64)
    upper = np.asarray(upper, dtype=np.float64)
    inside = (values >= lower) & (values <= upper)
    width = upper - lower
    folded = np.mod(values - lower, 2 * width)
    folded = np.where(folded > width, 2 * width - folded, folded)
    # The clip only absorbs rounding of the fold; it never moves a value by more.
    return np.where(inside, values, np.clip(lower + folded, lower, upper))


def _check_probability(name: str, value: Any) -> float:
    if not is_real(value) or not 0 <= value <= 1:
        raise ValueError(f"{name} must be a probability in [0, 1], got {value!r}")
    return float(value)


def _short_repr(value: Any, limit: int = 2000) -> str:
    """``repr(value)``, cut to ``limit`` characters; never raises."""
    try:
        text = repr(value)
    except Exception as exc:  # a repr that fails must not lose the batch
        text = f"<{type(value).__name__}: repr failed: {type(exc).__name__}>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _pick(items: list[Any], rng: np.random.Generator) -> Any:
    """One element, uniformly."""
    return items[int(rng.integers(len(items)))]


def _branches(m: Morphology) -> list[_Branch]:
    """Every non-root module with its parent and face, in walk order."""
    return [(module, parent, face) for module, parent, face, _ in m.walk()
            if parent is not None and face is not None]


def _subtree_ids(module: Module) -> set[int]:
    """``id`` of every module of a subtree."""
    ids, stack = set(), [module]
    while stack:
        node = stack.pop()
        ids.add(id(node))
        stack.extend(node.children.values())
    return ids


def _random_module(rng: np.random.Generator) -> Module:
    """A new leaf: uniform type, uniform rotation, uniform controller for a servo."""
    kind = MODULE_TYPES[int(rng.integers(len(MODULE_TYPES)))]
    rotation = int(rng.integers(4))
    controller = WaveController.from_array(rng.uniform(LOWER, UPPER)) if kind == SERVO else None
    return Module(kind, rotation, controller)


class MorphologyRepresentation(ObjectRepresentation):
    """Morphology trees with the paper's add / remove / rotate mutation and branch exchange.

    See the module docstring for the exact rules at the edges.

    Parameters
    ----------
    p_morph : float
        Probability that a mutation changes the body (one add, remove or rotate).
    p_ctrl : float
        Probability that a mutation perturbs the controllers (all of them).
    sigma : float
        Standard deviation of the controller noise, as a fraction of each parameter's
        range (``upper - lower``).
    max_modules : int
        Largest number of modules (eta), at least 1.
    max_depth : int
        Largest depth (delta); the root has depth 0.
    """

    #: Morphologies are worth keeping in the lineage store.
    store_genomes: bool = True

    def __init__(
        self,
        *,
        p_morph: float = 0.2,
        p_ctrl: float = 1.0,
        sigma: float = 0.01,
        max_modules: int = MAX_MODULES,
        max_depth: int = MAX_DEPTH,
    ) -> None:
        self.p_morph = _check_probability("p_morph", p_morph)
        self.p_ctrl = _check_probability("p_ctrl", p_ctrl)
        self.sigma = check_non_negative("sigma", sigma)
        self.max_modules = check_int("max_modules", max_modules, 1)
        self.max_depth = check_int("max_depth", max_depth, 0)

    # ------------------------------------------------------------------ public API

    def random_one(self, rng: np.random.Generator) -> Morphology:
        """A random tree: uniform size in ``1..max_modules``, modules at random sites.

        Parameters
        ----------
        rng : numpy.random.Generator
            Source of randomness.

        Returns
        -------
        Morphology
            Stops early, full, if the depth limit leaves no free site.
        """
        size = int(rng.integers(1, self.max_modules + 1))
        m = Morphology()
        while m.size() < size and self._add(m, rng):
            pass
        return m

    def mutate_one(self, genome: Morphology, rng: np.random.Generator) -> Morphology:
        """A mutated copy: maybe one body change, then maybe noise on the controllers.

        Parameters
        ----------
        genome : Morphology
            The parent (structurally valid, see :func:`~qdmod.robots.encoding.validate`);
            it is not modified.
        rng : numpy.random.Generator
            Source of randomness.

        Returns
        -------
        Morphology
            A new tree within the limits.
        """
        child = self._usable(genome, rng).copy()
        self._enforce_limits(child, rng)
        if rng.random() < self.p_morph:
            self._mutate_body(child, rng)
        if rng.random() < self.p_ctrl:
            self._mutate_controllers(child, rng)
        return child

    def crossover_one(
        self, first: Morphology, second: Morphology, rng: np.random.Generator
    ) -> Morphology:
        """Branch exchange: ``first`` with one of its branches replaced by one of ``second``.

        Parameters
        ----------
        first : Morphology
            The parent that gives the trunk; not modified.
        second : Morphology
            The parent that gives the branch (copied); not modified.
        rng : numpy.random.Generator
            Source of randomness.

        Returns
        -------
        Morphology
            A new tree within the limits; a copy of ``first`` if either parent is a
            lone root.
        """
        first, second = self._usable(first, rng), self._usable(second, rng)
        child = first.copy()
        receivers, donors = _branches(child), _branches(second)
        if not receivers or not donors:
            self._enforce_limits(child, rng)
            return child
        _, parent, face = _pick(receivers, rng)
        branch = _pick(donors, rng)[0].copy()
        parent.children[face] = branch
        protected = _subtree_ids(branch)
        self._enforce_limits(child, rng, protected)
        return child

    def config(self) -> dict[str, Any]:
        """The representation's parameters, as JSON-serialisable values."""
        return {
            "name": "morphology",
            "p_morph": self.p_morph,
            "p_ctrl": self.p_ctrl,
            "sigma": self.sigma,
            "max_modules": self.max_modules,
            "max_depth": self.max_depth,
        }

    def to_json(self, genome: Morphology) -> str:
        """The genome's JSON text.

        Parameters
        ----------
        genome : Morphology
            The tree to write.

        Returns
        -------
        str
            As :func:`qdmod.robots.encoding.to_json` writes it.
        """
        return encoding.to_json(genome)

    def from_json(self, text: str) -> Morphology:
        """Reads a genome, checking it is within this representation's limits.

        Parameters
        ----------
        text : str
            JSON text as :meth:`to_json` writes it.

        Returns
        -------
        Morphology
            A new, validated tree.

        Raises
        ------
        qdmod.robots.encoding.MorphologyError
            For malformed text or a tree over ``max_modules`` or ``max_depth``.
        """
        return encoding.from_json(text, max_modules=self.max_modules, max_depth=self.max_depth)

    def serialize(self, genome: Morphology) -> str:
        """One genome as text for the lineage store (its JSON, see :meth:`to_json`).

        Never raises, so that a batch holding a broken genome (which its evaluation
        records as failed) is still recorded: a genome with no JSON form (a NaN
        controller value, a cycle, not a tree at all) is written as a document of
        format :data:`UNWRITABLE_FORMAT` holding the error and the start of its
        ``repr``, which :meth:`deserialize` rejects with a
        :class:`~qdmod.robots.encoding.MorphologyError`.
        """
        try:
            return self.to_json(genome)
        except encoding.MorphologyError as error:
            return json.dumps({"format": UNWRITABLE_FORMAT, "error": str(error),
                               "genome": _short_repr(genome)})

    def deserialize(self, text: str) -> Morphology:
        """Inverse of :meth:`serialize`."""
        return self.from_json(text)

    def structure_changed(self, parent: Morphology, child: Morphology) -> bool:
        """Whether the child's body (modules, faces, rotations) differs from the parent's."""
        return encoding.body_json(parent) != encoding.body_json(child)

    def __repr__(self) -> str:
        """The representation as its constructor call with the parameters of :meth:`config`."""
        args = ", ".join(f"{k}={v!r}" for k, v in self.config().items() if k != "name")
        return f"{type(self).__name__}({args})"

    def _usable(self, genome: Morphology, rng: np.random.Generator) -> Morphology:
        """``genome`` if it is a valid tree (limits aside), else a new random one."""
        try:
            encoding.validate(genome, max_modules=None, max_depth=None)
        except encoding.MorphologyError:
            return self.random_one(rng)
        return genome

    # ------------------------------------------------------------------ body

    def _possible_operations(self, m: Morphology) -> list[str]:
        ops = []
        if m.size() < self.max_modules and m.sites(self.max_depth):
            ops.append("add")
        if m.size() > 1:
            ops += ["remove", "rotate"]
        return ops

    def _mutate_body(self, m: Morphology, rng: np.random.Generator) -> str | None:
        """Applies one uniformly chosen possible operation in place; returns its name."""
        ops = self._possible_operations(m)
        if not ops:
            return None
        op: str = _pick(ops, rng)
        if op == "add":
            self._add(m, rng)
        elif op == "remove":
            _, parent, face = _pick(_branches(m), rng)
            del parent.children[face]
        else:
            module = _pick(_branches(m), rng)[0]
            module.rotation = (int(module.rotation) + int(rng.integers(1, 4))) % 4
        return op

    def _add(self, m: Morphology, rng: np.random.Generator) -> bool:
        """Attaches a random module at a random free site; False if there is none."""
        sites = m.sites(self.max_depth)
        if not sites:
            return False
        site = _pick(sites, rng)
        site.parent.children[site.face] = _random_module(rng)
        return True

    # ------------------------------------------------------------------ controllers

    def _mutate_controllers(self, m: Morphology, rng: np.random.Generator) -> None:
        """Gaussian noise scaled by each parameter's range, bounced back into the bounds."""
        scale = self.sigma * (UPPER - LOWER)
        for servo in m.servos():
            assert servo.controller is not None  # the parent is valid: its servos have one
            values = servo.controller.as_array() + rng.normal(0.0, scale)
            servo.controller = WaveController.from_array(bounce_back(values, LOWER, UPPER))

    # ------------------------------------------------------------------ limits

    def _enforce_limits(
        self, m: Morphology, rng: np.random.Generator, protected: set[int] | None = None
    ) -> None:
        """Prunes below ``max_depth``, then removes leaves until ``max_modules`` fit."""
        for module, _, _, depth in m.walk():
            if depth == self.max_depth:
                module.children.clear()
        protected = protected or set()
        size = m.size()
        while size > self.max_modules:
            leaves = [b for b in _branches(m) if not b[0].children]
            preferred = [b for b in leaves if id(b[0]) not in protected]
            _, parent, face = _pick(preferred or leaves, rng)
            del parent.children[face]
            size -= 1
