"""Random init, mutation and crossover of morphology genomes (the paper's operators)."""

from __future__ import annotations

import itertools
import random
from collections import Counter

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from qdmod.individuals import object_array
from qdmod.robots.controller import LOWER, UPPER, WaveController
from qdmod.robots.encoding import MorphologyError, canonical_json, to_json, validate
from qdmod.robots.morphology import Module, Morphology
from qdmod.robots.operators import MorphologyRepresentation, bounce_back

from morphology_strategies import morphologies

SETTINGS = settings(max_examples=60, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])
RANGE = UPPER - LOWER
MIDDLE = (LOWER + UPPER) / 2


def within(n: int, trials: int, p: float, k: float = 5.0) -> bool:
    """Whether ``n`` successes out of ``trials`` agree with probability ``p`` (k sd)."""
    sd = np.sqrt(trials * p * (1 - p))
    return abs(n - trials * p) <= k * sd + 1e-9


# --------------------------------------------------------------------------- strategies


representations = st.builds(
    MorphologyRepresentation,
    p_morph=st.floats(0, 1),
    p_ctrl=st.floats(0, 1),
    sigma=st.floats(0, 3),
    max_modules=st.integers(1, 25),
    max_depth=st.integers(0, 5),
)
seeds = st.integers(0, 2**63 - 1)


def servo(children: dict[str, Module] | None = None, rotation: int = 0,
          values: np.ndarray = MIDDLE) -> Module:
    return Module("servo", rotation, WaveController.from_array(values), children or {})


def rect(children: dict[str, Module] | None = None, rotation: int = 0) -> Module:
    return Module("rect", rotation, None, children or {})


def medium() -> Morphology:
    """Ten modules, depth 3, four servos at the middle of their bounds."""
    return Morphology(rect({
        "front": servo({"front": rect({"left": servo()}), "right": rect()}),
        "left": rect({"top": servo(rotation=2)}, rotation=1),
        "top": servo({"left": rect(rotation=3)}),
        "back": rect(),
    }))


def full_root() -> Morphology:
    """The root with a leaf on each of its five faces."""
    return Morphology(rect({f: rect() for f in ("front", "left", "right", "top", "back")}))


def nonroot(m: Morphology) -> list[tuple[Module, Module, str]]:
    return [(x, p, f) for x, p, f, _ in m.walk() if p is not None]


def state(m: Morphology) -> tuple[str, list[bytes]]:
    """Everything about a tree, controllers bit for bit."""
    return canonical_json(m), [s.controller.as_array().tobytes() for s in m.servos()]


def removals(m: Morphology, leaves_only: bool = False) -> set[str]:
    """Canonical forms of ``m`` with one non-root subtree (or leaf) removed."""
    out = set()
    for i, (module, _, _) in enumerate(nonroot(m)):
        if leaves_only and module.children:
            continue
        c = m.copy()
        _, parent, face = nonroot(c)[i]
        del parent.children[face]
        out.add(canonical_json(c))
    return out


def rotations(m: Morphology) -> set[str]:
    """Canonical forms of ``m`` with one non-root module turned to another orientation."""
    out = set()
    for i in range(len(nonroot(m))):
        for turn in (1, 2, 3):
            c = m.copy()
            module = nonroot(c)[i][0]
            module.rotation = (module.rotation + turn) % 4
            out.add(canonical_json(c))
    return out


class Outcomes:
    """What one body operation can make of ``parent`` (controllers unchanged)."""

    def __init__(self, parent: Morphology) -> None:
        self.parent = parent
        self.text = canonical_json(parent)
        self.removed = removals(parent)
        self.rotated = rotations(parent)

    def classify(self, child: Morphology) -> str:
        """Which operation turned the parent into ``child``."""
        text = canonical_json(child)
        if text == self.text:
            return "none"
        if child.size() == self.parent.size() + 1 and self.text in removals(child, True):
            return "add"
        if text in self.removed:
            return "remove"
        if text in self.rotated:
            return "rotate"
        return "other"


# --------------------------------------------------------------------------- parameters


def test_defaults_and_config() -> None:
    rep = MorphologyRepresentation()
    assert rep.config() == {"name": "morphology", "p_morph": 0.2, "p_ctrl": 1.0,
                            "sigma": 0.01, "max_modules": 20, "max_depth": 4}
    assert "p_morph=0.2" in repr(rep)
    custom = MorphologyRepresentation(p_morph=0.5, p_ctrl=0.0, sigma=0.1, max_modules=7,
                                      max_depth=2)
    assert custom.config()["max_modules"] == 7 and custom.max_depth == 2
    assert rep.solution_dim == () and rep.solution_dtype is object


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"p_morph": -0.1}, "p_morph"), ({"p_morph": 1.5}, "p_morph"),
        ({"p_morph": float("nan")}, "p_morph"), ({"p_morph": True}, "p_morph"),
        ({"p_morph": "0.2"}, "p_morph"),
        ({"p_ctrl": 2}, "p_ctrl"), ({"p_ctrl": None}, "p_ctrl"),
        ({"sigma": -0.01}, "sigma"), ({"sigma": float("inf")}, "sigma"),
        ({"sigma": float("nan")}, "sigma"), ({"sigma": False}, "sigma"),
        ({"max_modules": 0}, "max_modules"), ({"max_modules": 2.5}, "max_modules"),
        ({"max_modules": True}, "max_modules"),
        ({"max_depth": -1}, "max_depth"), ({"max_depth": 1.0}, "max_depth"),
    ],
)
def test_invalid_parameters_are_named(kwargs: dict, name: str) -> None:
    # qdmod's rule: a value of the wrong type (a bool or 2.5 for an integer, a bool for
    # sigma) is a TypeError, one of the right type but out of range a ValueError; a bad
    # probability is a ValueError either way.
    value = kwargs[name]
    right_type = int | float if name == "sigma" else int
    wrong_type = (name in ("max_modules", "max_depth", "sigma")
                  and (isinstance(value, bool) or not isinstance(value, right_type)))
    with pytest.raises(TypeError if wrong_type else ValueError, match=name):
        MorphologyRepresentation(**kwargs)


def test_parameters_are_keyword_only() -> None:
    with pytest.raises(TypeError):
        MorphologyRepresentation(0.2)  # type: ignore[misc]


# --------------------------------------------------------------------------- validity


@SETTINGS
@given(representations, seeds)
def test_random_trees_are_valid(rep: MorphologyRepresentation, seed: int) -> None:
    rng = np.random.default_rng(seed)
    for m in rep.random(5, rng):
        validate(m, rep.max_modules, rep.max_depth)
        assert 1 <= m.size() <= rep.max_modules


@SETTINGS
@given(representations, seeds, morphologies(max_modules=30, max_depth=6))
def test_mutants_are_valid_and_parents_untouched(rep: MorphologyRepresentation, seed: int,
                                                 parent: Morphology) -> None:
    before = state(parent)
    rng = np.random.default_rng(seed)
    for _ in range(3):
        child = rep.mutate_one(parent, rng)
        validate(child, rep.max_modules, rep.max_depth)
        assert child.root is not parent.root
    assert state(parent) == before


@SETTINGS
@given(representations, seeds, morphologies(max_modules=30, max_depth=6),
       morphologies(max_modules=30, max_depth=6))
def test_children_are_valid_and_parents_untouched(rep: MorphologyRepresentation, seed: int,
                                                  first: Morphology,
                                                  second: Morphology) -> None:
    before = state(first), state(second)
    rng = np.random.default_rng(seed)
    for _ in range(3):
        child = rep.crossover_one(first, second, rng)
        validate(child, rep.max_modules, rep.max_depth)
        modules = {id(x) for x in child.modules()}
        assert modules.isdisjoint(id(x) for x in first.modules() + second.modules())
    assert (state(first), state(second)) == before


@SETTINGS
@given(morphologies(), seeds)
def test_over_limit_inputs_are_trimmed_to_exactly_the_limit(parent: Morphology,
                                                            seed: int) -> None:
    rep = MorphologyRepresentation(p_morph=0.0, p_ctrl=0.0, max_modules=5, max_depth=2)
    child = rep.mutate_one(parent, np.random.default_rng(seed))
    validate(child, 5, 2)
    pruned = parent.copy()
    for module, _, _, depth in pruned.walk():
        if depth == 2:
            module.children.clear()
    assert child.size() == min(5, pruned.size())


def test_global_random_state_is_not_used() -> None:
    np.random.seed(1)  # noqa: NPY002 - the legacy global state is what is checked
    random.seed(1)
    np_state, py_state = np.random.get_state()[1].copy(), random.getstate()  # noqa: NPY002
    rep = MorphologyRepresentation(p_morph=1.0)
    rng = np.random.default_rng(0)
    pop = rep.random(20, rng)
    rep.crossover(pop, rep.mutate(pop, rng), rng)
    assert (np.random.get_state()[1] == np_state).all()  # noqa: NPY002
    assert random.getstate() == py_state


# --------------------------------------------------------------------------- random init


def test_random_size_is_uniform() -> None:
    rep = MorphologyRepresentation()
    rng = np.random.default_rng(12)
    trials = 2000
    sizes = Counter(rep.random_one(rng).size() for _ in range(trials))
    assert set(sizes) == set(range(1, 21))
    for size in range(1, 21):
        assert within(sizes[size], trials, 1 / 20), (size, sizes[size])


def test_random_modules_are_uniform() -> None:
    rep = MorphologyRepresentation()
    rng = np.random.default_rng(3)
    modules = [x for _ in range(300) for x in nonroot(rep.random_one(rng))]
    kinds = Counter(x.kind for x, _, _ in modules)
    turns = Counter(x.rotation for x, _, _ in modules)
    assert within(kinds["servo"], len(modules), 0.5)
    for r in range(4):
        assert within(turns[r], len(modules), 0.25)
    values = np.array([x.controller.as_array() for x, _, _ in modules if x.kind == "servo"])
    assert (values >= LOWER).all() and (values <= UPPER).all()
    # Uniform on the bounds: mean at the middle, sd range / sqrt(12).
    n = len(values)
    assert np.all(np.abs(values.mean(axis=0) - MIDDLE) < 5 * RANGE / np.sqrt(12 * n))
    assert np.allclose(values.std(axis=0), RANGE / np.sqrt(12), rtol=0.05)


def test_random_init_stops_when_the_depth_limit_is_full() -> None:
    rep = MorphologyRepresentation(max_depth=1)
    rng = np.random.default_rng(5)
    trials = 1000
    sizes = Counter(rep.random_one(rng).size() for _ in range(trials))
    assert max(sizes) == 6  # root + its five faces
    assert within(sizes[6], trials, 15 / 20)
    for size in range(1, 6):
        assert within(sizes[size], trials, 1 / 20)
    assert MorphologyRepresentation(max_depth=0).random_one(rng).size() == 1
    assert MorphologyRepresentation(max_modules=1).random_one(rng).size() == 1


# --------------------------------------------------------------------------- body mutation


def operation_counts(rep: MorphologyRepresentation, parent: Morphology, trials: int,
                     seed: int = 0) -> Counter:
    rng = np.random.default_rng(seed)
    outcomes = Outcomes(parent)
    return Counter(outcomes.classify(rep.mutate_one(parent, rng)) for _ in range(trials))


def test_each_operation_is_equally_likely() -> None:
    rep = MorphologyRepresentation(p_morph=1.0, p_ctrl=0.0)
    trials = 1500
    counts = operation_counts(rep, medium(), trials)
    assert set(counts) == {"add", "remove", "rotate"}
    for op in ("add", "remove", "rotate"):
        assert within(counts[op], trials, 1 / 3), counts


def test_a_lone_root_can_only_grow() -> None:
    rep = MorphologyRepresentation(p_morph=1.0, p_ctrl=0.0)
    counts = operation_counts(rep, Morphology(), 200)
    assert counts == Counter({"add": 200})


def test_a_full_tree_cannot_grow() -> None:
    parent = medium()
    rep = MorphologyRepresentation(p_morph=1.0, p_ctrl=0.0, max_modules=parent.size())
    trials = 600
    counts = operation_counts(rep, parent, trials)
    assert set(counts) == {"remove", "rotate"}
    assert within(counts["remove"], trials, 1 / 2)


def test_a_tree_without_free_sites_cannot_grow() -> None:
    rep = MorphologyRepresentation(p_morph=1.0, p_ctrl=0.0, max_depth=1)
    counts = operation_counts(rep, full_root(), 300)
    assert set(counts) == {"remove", "rotate"}


def test_nothing_possible_leaves_the_body_alone() -> None:
    for rep in (MorphologyRepresentation(p_morph=1.0, p_ctrl=0.0, max_depth=0),
                MorphologyRepresentation(p_morph=1.0, p_ctrl=0.0, max_modules=1)):
        assert operation_counts(rep, Morphology(), 20) == Counter({"none": 20})


def test_morphological_mutation_rate() -> None:
    rep = MorphologyRepresentation(p_morph=0.2, p_ctrl=0.0)
    trials = 2000
    counts = operation_counts(rep, medium(), trials)
    assert within(trials - counts["none"], trials, 0.2), counts
    assert counts["other"] == 0


def test_rotation_picks_each_other_orientation_equally() -> None:
    parent = Morphology(rect({"front": servo(rotation=1)}))
    rep = MorphologyRepresentation(p_morph=1.0, p_ctrl=0.0, max_modules=2)
    rng = np.random.default_rng(9)
    turns = Counter()
    for _ in range(1200):
        child = rep.mutate_one(parent, rng)
        if child.size() == 2:
            turns[child.root.children["front"].rotation] += 1
    assert set(turns) == {0, 2, 3}
    for r in (0, 2, 3):
        assert within(turns[r], sum(turns.values()), 1 / 3)


def test_additions_use_every_free_site() -> None:
    rep = MorphologyRepresentation(p_morph=1.0, p_ctrl=0.0)
    rng = np.random.default_rng(4)
    faces = Counter(next(iter(rep.mutate_one(Morphology(), rng).root.children))
                    for _ in range(1000))
    assert set(faces) == {"front", "left", "right", "top", "back"}
    for face in faces:
        assert within(faces[face], 1000, 1 / 5)


def test_no_mutation_leaves_the_genome_unchanged() -> None:
    rep = MorphologyRepresentation(p_morph=0.0, p_ctrl=0.0)
    parent = medium()
    child = rep.mutate_one(parent, np.random.default_rng(0))
    assert state(child) == state(parent)
    assert child is not parent and child.root is not parent.root
    child.root.children.clear()
    assert parent.size() == 10


@SETTINGS
@given(morphologies(), seeds)
def test_no_mutation_property(parent: Morphology, seed: int) -> None:
    rep = MorphologyRepresentation(p_morph=0.0, p_ctrl=0.0)
    assert state(rep.mutate_one(parent, np.random.default_rng(seed))) == state(parent)


@SETTINGS
@given(morphologies(), seeds)
def test_body_mutation_is_exactly_one_operation(parent: Morphology, seed: int) -> None:
    rep = MorphologyRepresentation(p_morph=1.0, p_ctrl=0.0)
    child = rep.mutate_one(parent, np.random.default_rng(seed))
    assert Outcomes(parent).classify(child) in {"add", "remove", "rotate"}


# --------------------------------------------------------------------------- controllers


def controller_steps(rep: MorphologyRepresentation, parent: Morphology,
                     trials: int) -> np.ndarray:
    rng = np.random.default_rng(21)
    base = np.array([s.controller.as_array() for s in parent.servos()])
    out = []
    for _ in range(trials):
        child = rep.mutate_one(parent, rng)
        out.append(np.array([s.controller.as_array() for s in child.servos()]) - base)
    return np.concatenate(out)


def test_controller_noise_matches_sigma_times_range() -> None:
    rep = MorphologyRepresentation(p_morph=0.0, p_ctrl=1.0, sigma=0.01)
    steps = controller_steps(rep, medium(), 1500)  # 6000 samples per parameter
    expected = 0.01 * RANGE
    assert np.allclose(steps.std(axis=0), expected, rtol=0.05)
    assert np.all(np.abs(steps.mean(axis=0)) < 5 * expected / np.sqrt(len(steps)))
    assert np.all(steps != 0.0)


def test_other_sigmas_scale_the_noise() -> None:
    rep = MorphologyRepresentation(p_morph=0.0, p_ctrl=1.0, sigma=0.05)
    steps = controller_steps(rep, medium(), 500)
    assert np.allclose(steps.std(axis=0), 0.05 * RANGE, rtol=0.08)


def test_controller_mutation_rate_and_body_unchanged() -> None:
    rep = MorphologyRepresentation(p_morph=0.0, p_ctrl=0.3)
    rng = np.random.default_rng(2)
    parent = medium()
    changed = 0
    for _ in range(1000):
        child = rep.mutate_one(parent, rng)
        assert [x.kind for x in child.modules()] == [x.kind for x in parent.modules()]
        changed += child != parent
    assert within(changed, 1000, 0.3)


def test_noise_at_the_bound_bounces_back_inside() -> None:
    parent = Morphology(rect({"front": servo(values=UPPER)}))
    rep = MorphologyRepresentation(p_morph=0.0, p_ctrl=1.0, sigma=0.01)
    steps = controller_steps(rep, parent, 3000)
    assert np.all(steps <= 0.0)
    # Reflected normal: the mean step is -sd * sqrt(2 / pi).
    sd = 0.01 * RANGE
    assert np.allclose(steps.mean(axis=0), -sd * np.sqrt(2 / np.pi), rtol=0.06)


def test_huge_noise_stays_within_bounds() -> None:
    parent = medium()
    rep = MorphologyRepresentation(p_morph=0.0, p_ctrl=1.0, sigma=50.0)
    rng = np.random.default_rng(8)
    values = np.array([s.controller.as_array() for _ in range(300)
                       for s in rep.mutate_one(parent, rng).servos()])
    assert (values >= LOWER).all() and (values <= UPPER).all()
    # Folding a very wide normal onto the range is close to uniform.
    se = RANGE / np.sqrt(12 * len(values))
    assert np.all(np.abs(values.mean(axis=0) - MIDDLE) < 5 * se)


def test_bounce_back_by_hand() -> None:
    lo, hi = np.array([0.0]), np.array([1.0])
    cases = {0.5: 0.5, 1.0: 1.0, 0.0: 0.0, 1.25: 0.75, -0.25: 0.25, 2.25: 0.25,
             -1.25: 0.75, 3.0: 1.0, -2.0: 0.0, 4.5: 0.5}
    for value, expected in cases.items():
        assert bounce_back(np.array([value]), lo, hi)[0] == pytest.approx(expected, abs=1e-12)
    inside = MIDDLE + 0.1 * RANGE
    assert (bounce_back(inside, LOWER, UPPER) == inside).all()


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-1e9, 1e9), min_size=4, max_size=4))
def test_bounce_back_always_lands_inside(values: list[float]) -> None:
    out = bounce_back(np.array(values), LOWER, UPPER)
    assert (out >= LOWER).all() and (out <= UPPER).all()
    WaveController.from_array(out)


# --------------------------------------------------------------------------- crossover


def test_crossover_with_a_lone_root_copies_first() -> None:
    rep = MorphologyRepresentation()
    rng = np.random.default_rng(0)
    for first, second in ((medium(), Morphology()), (Morphology(), medium())):
        child = rep.crossover_one(first, second, rng)
        assert state(child) == state(first) and child.root is not first.root


def exchanges(first: Morphology, second: Morphology) -> set[str]:
    """Every child branch exchange can make, as canonical forms."""
    out = set()
    for i in range(len(nonroot(first))):
        for branch, _, _ in nonroot(second):
            c = first.copy()
            _, parent, face = nonroot(c)[i]
            parent.children[face] = branch.copy()
            out.add(canonical_json(c))
    return out


@settings(max_examples=40, deadline=None)
@given(morphologies(max_modules=12), morphologies(max_modules=12), seeds)
def test_crossover_is_a_branch_exchange(first: Morphology, second: Morphology,
                                        seed: int) -> None:
    rep = MorphologyRepresentation(max_modules=100, max_depth=10)  # no trimming
    child = rep.crossover_one(first, second, np.random.default_rng(seed))
    if first.size() == 1 or second.size() == 1:
        assert child == first
    else:
        assert canonical_json(child) in exchanges(first, second)


def trimmed_exchanges(second: Morphology, limit: int = 20) -> set[str]:
    """Children of ``full_root()`` and ``second``: one leaf swapped for a branch of
    ``second``, then as many of the other (identical) leaves dropped as the limit needs."""
    out = set()
    faces = list(full_root().root.children)
    for face in faces:
        for branch, _, _ in nonroot(second):
            base = full_root()
            base.root.children[face] = branch.copy()
            others = [f for f in faces if f != face]
            excess = max(0, base.size() - limit)
            for dropped in itertools.combinations(others, excess):
                c = base.copy()
                for f in dropped:
                    del c.root.children[f]
                out.add(canonical_json(c))
    return out


@settings(max_examples=40, deadline=None)
@given(morphologies(), seeds)
def test_trimming_keeps_the_received_branch(second: Morphology, seed: int) -> None:
    # A branch of `second` has at most 19 modules and 3 levels, so hung from the root
    # of `first` it always fits: only first's own leaves may be trimmed.
    rep = MorphologyRepresentation()
    child = rep.crossover_one(full_root(), second, np.random.default_rng(seed))
    validate(child)
    if second.size() == 1:
        assert child == full_root()
    else:
        assert canonical_json(child) in trimmed_exchanges(second)


def test_trimming_by_hand() -> None:
    branch = rect({f: rect({g: rect() for g in ("front", "left", "right")})
                   for f in ("front", "left", "right", "top")})
    second = Morphology(rect({"front": branch}))
    assert branch.size() == 17
    allowed = trimmed_exchanges(second)
    rep = MorphologyRepresentation()
    rng = np.random.default_rng(11)
    sizes = Counter()
    for _ in range(300):
        child = rep.crossover_one(full_root(), second, rng)
        assert canonical_json(child) in allowed
        sizes[child.size()] += 1
    # The whole 17-module branch (one of 17 candidates) leaves room for 3 of 4 leaves.
    assert within(sizes[20], 300, 1 / 17)


def test_crossover_picks_sites_uniformly() -> None:
    first = full_root()
    second = Morphology(rect({"front": servo()}))
    rep = MorphologyRepresentation()
    rng = np.random.default_rng(6)
    faces = Counter()
    for _ in range(1000):
        child = rep.crossover_one(first, second, rng)
        (face,) = [f for f, x in child.root.children.items() if x.kind == "servo"]
        faces[face] += 1
    assert len(faces) == 5
    for face in faces:
        assert within(faces[face], 1000, 1 / 5)


def test_crossover_trims_to_the_size_limit() -> None:
    first = medium()  # 10 modules
    big = Morphology(rect({"front": rect({f: rect({g: rect() for g in ("front", "left")})
                                          for f in ("front", "left", "right", "top")})}))
    assert big.size() == 14
    rep = MorphologyRepresentation(max_modules=12)
    rng = np.random.default_rng(1)
    for _ in range(100):
        child = rep.crossover_one(first, big, rng)
        validate(child, 12, 4)
        assert child.size() <= 12


def test_crossover_prunes_below_the_depth_limit() -> None:
    deep = Morphology(rect({"front": rect({"front": rect({"front": rect()})})}))
    rep = MorphologyRepresentation(max_depth=3)
    rng = np.random.default_rng(0)
    depths = Counter()
    for _ in range(300):
        child = rep.crossover_one(deep, deep, rng)
        validate(child, 20, 3)
        assert child.size() == child.depth() + 1
        depths[child.depth()] += 1
    # A chain: the branch from depth d2 replaces the one at d1, reaching 3 + d1 - d2;
    # the three exchanges with d1 > d2 are cut back to depth 3.
    assert set(depths) == {1, 2, 3}
    assert within(depths[3], 300, 6 / 9) and within(depths[1], 300, 1 / 9)


# --------------------------------------------------------------------------- determinism


@settings(max_examples=25, deadline=None)
@given(representations, seeds)
def test_same_seed_same_offspring(rep: MorphologyRepresentation, seed: int) -> None:
    def run() -> list[str]:
        rng = np.random.default_rng(seed)
        pop = rep.random(6, rng)
        kids = rep.mutate(pop, rng)
        cross = rep.crossover(pop, kids[::-1], rng)
        return [to_json(m) for m in (*pop, *kids, *cross)]

    assert run() == run()


def test_different_seeds_differ() -> None:
    rep = MorphologyRepresentation()
    a = [to_json(m) for m in rep.random(10, np.random.default_rng(1))]
    b = [to_json(m) for m in rep.random(10, np.random.default_rng(2))]
    assert a != b


def test_batches_are_object_arrays() -> None:
    rep = MorphologyRepresentation()
    rng = np.random.default_rng(0)
    pop = rep.random(4, rng)
    assert pop.shape == (4,) and pop.dtype == object
    assert all(isinstance(m, Morphology) for m in pop)
    assert rep.mutate(pop, rng).shape == (4,)
    assert rep.crossover(pop, object_array(list(pop[::-1])), rng).shape == (4,)


# --------------------------------------------------------------------------- JSON helpers


def test_json_pass_throughs_check_the_limits() -> None:
    rep = MorphologyRepresentation(max_modules=5)
    m = medium()
    text = rep.to_json(m)
    assert text == to_json(m)
    with pytest.raises(MorphologyError, match="max_modules=5"):
        rep.from_json(text)
    assert MorphologyRepresentation().from_json(text) == m
    assert MorphologyRepresentation().deserialize(rep.serialize(m)) == m


def test_structure_changed_sees_the_body_not_the_controllers() -> None:
    rep = MorphologyRepresentation(p_morph=0.0, p_ctrl=1.0, sigma=0.1)
    rng = np.random.default_rng(4)
    parent = rep.random_one(rng)
    while not parent.servos():
        parent = rep.random_one(rng)
    retuned = rep.mutate_one(parent, rng)
    assert retuned != parent
    assert rep.structure_changed(parent, retuned) is False
    reshaped = MorphologyRepresentation(p_morph=1.0, p_ctrl=0.0).mutate_one(parent, rng)
    assert rep.structure_changed(parent, reshaped) is True
