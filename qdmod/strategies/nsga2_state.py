"""NSGA-II's state as data, for checkpoints: encoded, checked and decoded, never pickled.

:meth:`NSGA2.state_dict <qdmod.strategies.NSGA2.state_dict>` holds what
:class:`~qdmod.strategies.PopulationStrategy` records (the population and any seeded
genomes) and the entries of :func:`state_entries`: the variation's generator, the
genomes the first draw will still take, and pymoo's NSGA-II as it stands (its counters,
its generator and its individuals as columns). :func:`load_state_entries` checks those
entries, builds new pymoo individuals from them (``Population.new``; nothing is
unpickled) and sets them into a freshly set-up strategy's algorithm.
"""

from __future__ import annotations

from typing import Any, cast

import numpy as np
from pymoo.core.individual import Individual
from pymoo.core.population import Population

from qdmod.errors import StrategyError
from qdmod.individuals import Individuals, object_array
from qdmod.representation import Representation
from qdmod.state_encoding import (
    StateError,
    generator_from_state,
    generator_state,
    genomes_from_state,
    genomes_state,
)
from qdmod.strategies.nsga2_members import Member, Variation, as_variables, member_of, told_id
from qdmod.strategies.nsga2_pymoo import Algorithm

__all__ = ["load_state_entries", "state_entries"]


def state_entries(variation: Variation, algorithm: Algorithm,
                  population: Individuals | None, n_descriptors: int) -> dict[str, Any]:
    """NSGA-II's entries of its state: ``rng``, ``sampling_seeds`` and ``pymoo``.

    Parameters
    ----------
    variation : Variation
        The strategy's representation and generator.
    algorithm : Algorithm
        pymoo's NSGA-II, between two batches.
    population : Individuals or None
        The strategy's population (None before the first tell), the rows of pymoo's.
    n_descriptors : int
        The task's number of descriptors.

    Returns
    -------
    dict
        A :mod:`qdmod.state_encoding` tree.

    Raises
    ------
    qdmod.errors.StrategyError
        If pymoo's population is not ``population``.
    qdmod.state_encoding.StateError
        If a pymoo individual holds what the state does not store.
    """
    seeds = algorithm.initialization.sampling.seeds
    return {
        "rng": generator_state(variation.rng),
        "sampling_seeds": None if seeds is None
        else genomes_state(seeds, variation.representation),
        "pymoo": _pymoo_state(variation, algorithm, population, n_descriptors),
    }


def load_state_entries(state: dict[str, Any], variation: Variation, algorithm: Algorithm,
                       population: Individuals | None, init_size: int, n_descriptors: int,
                       ) -> None:
    """Restores the entries :func:`state_entries` recorded in ``state``.

    Every entry is checked and pymoo's individuals are built before anything is set, so
    on an error the variation and the algorithm are left as they were.

    Parameters
    ----------
    state : dict
        The strategy's whole state (a dict).
    variation : Variation
        The strategy's variation: its representation decodes the genomes, and it takes
        the generator.
    algorithm : Algorithm
        The strategy's pymoo NSGA-II, freshly set up; it takes the rest.
    population : Individuals or None
        The population just restored from ``state``, which pymoo's must be.
    init_size, n_descriptors : int
        The strategy's population size and the task's number of descriptors.

    Raises
    ------
    qdmod.state_encoding.StateError
        A missing or malformed entry (the message names it), or one that does not fit
        the strategy's parameters, task or population.
    """
    representation = variation.representation
    rng = generator_from_state(_entry(state, "rng", ""))
    seeds = _entry(state, "sampling_seeds", "")
    sampling_seeds = None if seeds is None else genomes_from_state(seeds, representation)
    parsed = _pymoo_from_state(_entry(state, "pymoo", ""), algorithm, representation,
                               population, init_size, n_descriptors)
    variation.rng = rng
    algorithm.initialization.sampling.seeds = sampling_seeds
    for name, value in parsed.pop("termination").items():
        setattr(algorithm.termination, name, value)
    algorithm.callback.is_initialized = parsed.pop("callback_initialized")
    algorithm.display.is_initialized = parsed.pop("display_initialized")
    algorithm.evaluator.n_eval = parsed.pop("n_eval")
    for name, value in parsed.items():  # random_state, counters, pop, off, opt
        setattr(algorithm, name, value)


def _population_ids(population: Individuals | None) -> np.ndarray:
    """The ids of the population's rows, in order (none before the first tell)."""
    if population is None or population.ids is None:
        return np.empty(0, dtype=np.int64)
    return population.ids


def _pymoo_state(variation: Variation, algorithm: Algorithm, population: Individuals | None,
                 n_descriptors: int) -> dict[str, Any]:
    """The ``pymoo`` entry of :func:`state_entries`: pymoo's NSGA-II as it stands."""
    pop = algorithm.pop
    # Every individual pymoo refers to, once: the population first (in its order,
    # which is the order of the strategy's population), then the rest of the last batch.
    table: list[Individual] = [] if pop is None else list(pop)
    row_of = {id(ind): row for row, ind in enumerate(table)}

    def rows(individuals: Population | None) -> np.ndarray | None:
        if individuals is None:
            return None
        out = []
        for ind in individuals:
            if id(ind) not in row_of:
                row_of[id(ind)] = len(table)
                table.append(ind)
            out.append(row_of[id(ind)])
        return np.array(out, dtype=np.int64)

    off, opt = rows(algorithm.off), rows(algorithm.opt)
    n_pop = None if pop is None else len(pop)
    members = _members_state(table, algorithm.problem.n_obj, n_descriptors)
    if not np.array_equal(members["ids"][: n_pop or 0], _population_ids(population)):
        raise StrategyError("pymoo's population is not the strategy's population")
    extra = [member_of(ind).genome for ind in table[n_pop or 0:]]
    genomes = variation.stack(extra) if extra else variation.empty()
    termination = algorithm.termination
    return {
        "random_state": generator_state(algorithm.random_state),
        "is_initialized": bool(algorithm.is_initialized),
        "n_iter": None if algorithm.n_iter is None else int(algorithm.n_iter),
        "n_eval": int(algorithm.evaluator.n_eval),
        "start_time": algorithm.start_time,
        "force_termination": bool(termination.force_termination),
        "termination_perc": float(termination.perc),
        "callback_initialized": bool(algorithm.callback.is_initialized),
        "display_initialized": bool(algorithm.display.is_initialized),
        "n_pop": n_pop,
        "off": off,
        "opt": opt,
        "individuals": members,
        "other_genomes": genomes_state(genomes, variation.representation),
    }


def _pymoo_from_state(state: Any, algorithm: Algorithm, representation: Representation,
                      population: Individuals | None, init_size: int, n_descriptors: int,
                      ) -> dict[str, Any]:
    """The ``pymoo`` entry of :func:`load_state_entries`, checked and built, not set."""
    where = "pymoo"
    n_pop = _value(state, "n_pop", where, (int,), optional=True)
    is_initialized = _value(state, "is_initialized", where, (bool,))
    if (n_pop is None) != (population is None) or is_initialized != (n_pop is not None):
        raise StateError("the NSGA-II state's pymoo population, its 'is_initialized' and "
                         "its qdmod population disagree")
    if population is not None and len(population) != n_pop:
        raise StateError(f"the NSGA-II state's pymoo population has {n_pop} individuals, "
                         f"its qdmod population {len(population)}")
    if n_pop is not None and n_pop != init_size:
        raise StateError(f"the NSGA-II state has a population of {n_pop}, but this "
                         f"strategy's init_size is {init_size}")
    n_pop = n_pop or 0
    others = genomes_from_state(_entry(state, "other_genomes", where), representation)
    genomes: list[Any] = []
    if population is not None:
        genomes = [np.array(g) if isinstance(g, np.ndarray) else g
                   for g in population.genomes]
    genomes.extend(others)
    individuals = _members_from_state(
        _entry(state, "individuals", where), genomes, algorithm.problem.n_obj, n_descriptors,
    )
    ids = np.array([told_id(member_of(ind)) for ind in individuals[:n_pop]],
                   dtype=np.int64)
    if not np.array_equal(ids, _population_ids(population)):
        raise StateError("the NSGA-II state's pymoo population is not its qdmod "
                         "population (their ids differ)")

    def subset(key: str) -> Population | None:
        index = _entry(state, key, where)
        if index is None:
            return None
        if not isinstance(index, np.ndarray) or index.dtype.kind != "i" \
                or index.ndim != 1 or not np.all((index >= 0) & (index < len(genomes))):
            raise StateError(f"the NSGA-II state's '{where}.{key}' must be an int array "
                             f"of rows of its {len(genomes)} individuals, or None")
        return individuals[index]

    start_time = _value(state, "start_time", where, (float, int), optional=True)
    return {
        "random_state": generator_from_state(_entry(state, "random_state", where)),
        "is_initialized": is_initialized,
        "n_iter": _value(state, "n_iter", where, (int,), optional=True),
        "n_eval": _value(state, "n_eval", where, (int,)),
        "start_time": start_time,
        "termination": {
            "force_termination": _value(state, "force_termination", where, (bool,)),
            "perc": float(_value(state, "termination_perc", where, (float, int))),
        },
        "callback_initialized": _value(state, "callback_initialized", where, (bool,)),
        "display_initialized": _value(state, "display_initialized", where, (bool,)),
        "pop": None if population is None else individuals[np.arange(n_pop)],
        "off": subset("off"),
        "opt": subset("opt"),
    }


#: What pymoo keeps in an individual's ``data`` dict, as the dtype a state stores it in:
#: the front and crowding distance of the last survival that ranked it (read by the
#: tournament), and the generation that made it. An individual may lack some (an
#: offspring that survival did not reach has no rank).
_DATA_COLUMNS: dict[str, type[np.generic]] = {
    "rank": np.int64, "crowding": np.float64, "n_gen": np.int64, "n_iter": np.int64,
}


def _entry(state: Any, key: str, where: str) -> Any:
    """``state[key]``; a :class:`StateError` naming ``where.key`` if it is not there."""
    path = f"{where}.{key}" if where else key
    if not isinstance(state, dict):
        raise StateError(f"the NSGA-II state's {where or 'root'!r} must be a dict, got "
                         f"{type(state).__name__}")
    if key not in state:
        raise StateError(f"the NSGA-II state has no {path!r}")
    return state[key]


def _column(state: Any, key: str, where: str, kinds: str, shape: tuple[int, ...]
            ) -> np.ndarray:
    """The array ``state[key]``, checked to have a dtype kind in ``kinds`` and ``shape``."""
    value = _entry(state, key, where)
    if not isinstance(value, np.ndarray) or value.dtype.kind not in kinds \
            or value.shape != shape:
        got = (f"dtype {value.dtype}, shape {value.shape}" if isinstance(value, np.ndarray)
               else type(value).__name__)
        raise StateError(f"the NSGA-II state's '{where}.{key}' must be an array of shape "
                         f"{shape} (dtype kind {kinds!r}), got {got}")
    return value


def _value(state: Any, key: str, where: str, types: tuple[type, ...],
           optional: bool = False) -> Any:
    """The plain value ``state[key]``, checked to be one of ``types`` (or None)."""
    value = _entry(state, key, where)
    if value is None and optional:
        return None
    if not isinstance(value, types) or (bool not in types and isinstance(value, bool)):
        names = " or ".join(t.__name__ for t in types) + (" or None" if optional else "")
        raise StateError(f"the NSGA-II state's '{where}.{key}' must be {names}, got "
                         f"{value!r}")
    return value


def _members_state(table: list[Individual], n_obj: int, d: int) -> dict[str, Any]:
    """Individuals of pymoo as columns: all their :class:`Member` fields but the genome.

    Beside them, each one's objectives ``F`` and pymoo's ``data`` (:data:`_DATA_COLUMNS`).
    """
    members = [member_of(ind) for ind in table]
    n = len(members)
    diversity = np.full((n, d), np.nan)
    has_diversity = np.zeros(n, dtype=bool)
    objectives = np.empty((n, n_obj))
    data = {key: {"values": np.zeros(n, dtype=dtype), "present": np.zeros(n, dtype=bool)}
            for key, dtype in _DATA_COLUMNS.items()}
    for row, (ind, member) in enumerate(zip(table, members, strict=True)):
        if member.diversity is not None:
            diversity[row], has_diversity[row] = member.diversity, True
        f = np.asarray(ind.F, dtype=np.float64)
        if f.shape != (n_obj,):
            raise StateError(f"pymoo individual {row} has objectives of shape {f.shape}, "
                             f"not ({n_obj},): the NSGA-II state takes it between batches")
        objectives[row] = f
        # What is not stored must be what a new Individual has: qdmod never evaluates
        # through pymoo, so constraints and the evaluated set stay empty.
        if len(ind.evaluated) or np.size(ind.G) or np.size(ind.H):
            raise StateError(f"pymoo individual {row} has constraints or evaluated values, "
                             "which the NSGA-II state does not store")
        for key, value in ind.data.items():
            if key not in data:
                raise StateError(f"pymoo individual {row} holds {key!r}, which the NSGA-II "
                                 f"state does not store (it stores {sorted(data)})")
            data[key]["values"][row], data[key]["present"][row] = value, True
    return {
        "parents": np.array([m.parents for m in members], dtype=np.int64).reshape(n, 2),
        "operators": object_array([m.operator for m in members]),
        "ids": np.array([told_id(m) for m in members], dtype=np.int64),
        "fitness": np.array([m.fitness for m in members], dtype=np.float64),
        "descriptors": np.array([cast(np.ndarray, m.descriptors) for m in members],
                                dtype=np.float64).reshape(n, d),
        "ok": np.array([m.ok for m in members], dtype=bool),
        "diversity": diversity,
        "has_diversity": has_diversity,
        "F": objectives,
        "data": data,
    }


def _members_from_state(state: Any, genomes: list[Any], n_obj: int, d: int
                        ) -> Population:
    """The pymoo individuals :func:`_members_state` recorded, with ``genomes``."""
    where = "pymoo.individuals"
    n = len(genomes)
    parents = _column(state, "parents", where, "i", (n, 2))
    operators = _column(state, "operators", where, "O", (n,))
    if not all(isinstance(op, str) for op in operators):
        raise StateError(f"the NSGA-II state's '{where}.operators' must hold strings")
    ids = _column(state, "ids", where, "i", (n,))
    fitness = _column(state, "fitness", where, "f", (n,))
    descriptors = _column(state, "descriptors", where, "f", (n, d))
    ok = _column(state, "ok", where, "b", (n,))
    diversity = _column(state, "diversity", where, "f", (n, d))
    has_diversity = _column(state, "has_diversity", where, "b", (n,))
    objectives = _column(state, "F", where, "f", (n, n_obj))
    data = _entry(state, "data", where)
    columns = {}
    for key, dtype in _DATA_COLUMNS.items():
        column = _entry(data, key, f"{where}.data")
        kind = np.dtype(dtype).kind
        columns[key] = (_column(column, "values", f"{where}.data.{key}", kind, (n,)),
                        _column(column, "present", f"{where}.data.{key}", "b", (n,)))
    unknown = sorted(set(data) - set(_DATA_COLUMNS))
    if unknown:
        raise StateError(f"the NSGA-II state's '{where}.data' has unknown entries {unknown}")

    members = [
        Member(
            genome,
            (int(parents[row, 0]), int(parents[row, 1])),
            str(operators[row]),
            int(ids[row]),
            float(fitness[row]),
            np.array(descriptors[row], dtype=np.float64),
            bool(ok[row]),
            np.array(diversity[row], dtype=np.float64) if has_diversity[row] else None,
        )
        for row, genome in enumerate(genomes)
    ]
    individuals = Population.new("X", as_variables(members)) if n else Population.empty()
    for row, ind in enumerate(individuals):
        ind.F = np.array(objectives[row], dtype=np.float64)
        for key, (values, present) in columns.items():
            if present[row]:
                value = values[row]
                ind.data[key] = int(value) if value.dtype.kind == "i" else value
    return individuals
