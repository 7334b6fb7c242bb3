"""Columnar batches of individuals.

A batch is a set of parallel arrays, as in pyribs: one row per individual. Strategies
create offspring batches (genomes, parents, operators); the Optimizer assigns ids and
births and fills in the evaluation (fitness, descriptors, status, error).

Genomes are a numpy array whose first axis is the batch: ``(n, dim)`` floats for real
vectors, ``(n,)`` with ``dtype=object`` for any other genome type (trees, dicts ...).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import pandas as pd  # imported on first use: import qdmod stays cheap

#: Parent id meaning "no parent".
NO_PARENT = -1

#: Status of an evaluation that produced finite fitness and descriptors.
OK = "ok"
#: Status of an evaluation that raised or returned non-finite values.
FAILED = "failed"
#: Status of an evaluation whose physics went wrong (set by simulation tasks).
UNSTABLE = "unstable"


def object_array(items: list[Any] | tuple[Any, ...]) -> np.ndarray:
    """Builds a 1-D object array element-wise (never lets numpy broadcast nested data).

    Parameters
    ----------
    items : sequence
        Any Python objects, e.g. genomes.

    Returns
    -------
    numpy.ndarray
        Shape ``(len(items),)``, ``dtype=object``.
    """
    out = np.empty(len(items), dtype=object)
    for i, item in enumerate(items):
        out[i] = item
    return out


def filled(n: int, value: Any) -> np.ndarray:
    """A 1-D object array of ``n`` times ``value``.

    What ``np.full(n, value, dtype=object)`` makes, about six times faster (``np.full``
    fills object arrays element by element through a slow path).

    Parameters
    ----------
    n : int
    value : object
        E.g. :data:`OK` or an operator's name.

    Returns
    -------
    numpy.ndarray
        Shape ``(n,)``, ``dtype=object``.
    """
    out = np.empty(n, dtype=object)
    out.fill(value)
    return out


def concat_info(infos: list[dict[str, np.ndarray] | None],
                sizes: list[int]) -> dict[str, np.ndarray] | None:
    """Concatenates the ``info`` columns of consecutive parts of a batch, row-wise.

    A part that lacks a column (no info at all: a chunk whose evaluation failed whole)
    gets NaN rows for it, of the column's trailing shape in the other parts.

    Parameters
    ----------
    infos : list of dict or None
        Each part's info: name -> ``(n_i,)`` or ``(n_i, k)`` float64 array.
    sizes : list of int
        Each part's row count ``n_i``.

    Returns
    -------
    dict or None
        Name -> ``(sum n_i, ...)`` float64, names in the order first seen; None if no
        part has a column.

    Raises
    ------
    ValueError
        If a column has different trailing shapes in two parts (naming it).
    """
    trailing: dict[str, tuple[int, ...]] = {}
    for info in infos:
        for name, column in (info or {}).items():
            shape = tuple(np.shape(column)[1:])
            if trailing.setdefault(name, shape) != shape:
                raise ValueError(f"info column {name!r} has rows of shape {shape} in one "
                                 f"part and {trailing[name]} in another")
    if not trailing:
        return None
    return {name: np.concatenate([
        np.asarray(info[name], dtype=np.float64) if info is not None and name in info
        else np.full((size, *shape), np.nan) for info, size in zip(infos, sizes, strict=True)])
        for name, shape in trailing.items()}


def operators_from_parents(parents: np.ndarray) -> np.ndarray:
    """The operator of each row by the rule every built-in strategy follows.

    No parent: ``"init"``; one (``parents[:, 0]`` only): ``"mutation"``; two:
    ``"crossover"``. MAP-Elites' archive stores parents, not operators (an object field
    costs every ``add``), and gives its elites' operators by this rule.

    Parameters
    ----------
    parents : numpy.ndarray
        ``(n, 2)`` parent ids, :data:`NO_PARENT` for none.

    Returns
    -------
    numpy.ndarray
        ``(n,)`` object array of operator names.
    """
    parents = np.asarray(parents)
    names = np.array(["init", "mutation", "crossover"], dtype=object)
    operators: np.ndarray = names[(parents[:, 0] != NO_PARENT).astype(np.intp)
                                  + (parents[:, 1] != NO_PARENT)]
    return operators


@dataclass(frozen=True, eq=False)
class Individuals:
    """A batch of individuals, stored column by column.

    Attributes
    ----------
    genomes : numpy.ndarray
        ``(n, ...)`` genomes; see the module docstring.
    parents : numpy.ndarray
        ``(n, 2)`` int64 parent ids, :data:`NO_PARENT` where there is none.
    operators : numpy.ndarray
        ``(n,)`` str, the operator that made each individual ("init", "mutation",
        "crossover", ...).
    ids : numpy.ndarray or None
        ``(n,)`` int64 unique ids, assigned by the Optimizer.
    births : numpy.ndarray or None
        ``(n,)`` int64, the number of evaluations done when the individual was created.
    fitness : numpy.ndarray or None
        ``(n,)`` float64; NaN where the evaluation failed.
    descriptors : numpy.ndarray or None
        ``(n, d)`` float64; NaN where the evaluation failed.
    status : numpy.ndarray or None
        ``(n,)`` str: :data:`OK`, :data:`FAILED` or :data:`UNSTABLE`.
    errors : numpy.ndarray or None
        ``(n,)`` object, the error text of failed evaluations, else None.
    info : dict of str to numpy.ndarray, or None
        The task's per-evaluation information (:attr:`qdmod.task.Evaluations.info`):
        name -> ``(n,)`` or ``(n, k)`` float64. The Optimizer gives it to its
        callbacks (the lineage recorder stores it), not to the strategy.
    """

    genomes: np.ndarray
    parents: np.ndarray
    operators: np.ndarray
    ids: np.ndarray | None = None
    births: np.ndarray | None = None
    fitness: np.ndarray | None = None
    descriptors: np.ndarray | None = None
    status: np.ndarray | None = None
    errors: np.ndarray | None = None
    info: dict[str, np.ndarray] | None = None

    def __post_init__(self) -> None:
        """Checks that ``parents``, ``operators`` and every other field have a row per genome."""
        n = len(self.genomes)
        if self.parents.shape != (n, 2):
            raise ValueError(f"parents must have shape ({n}, 2), got {self.parents.shape}")
        if self.operators.shape != (n,):
            raise ValueError(f"operators must have shape ({n},), got {self.operators.shape}")
        for f in fields(self)[3:-1]:
            value = getattr(self, f.name)
            if value is not None and len(value) != n:
                raise ValueError(f"{f.name} has {len(value)} rows, genomes have {n}")
        for name, column in (self.info or {}).items():
            if len(column) != n:
                raise ValueError(f"info column {name!r} has {len(column)} rows, genomes "
                                 f"have {n}")

    @classmethod
    def offspring(
        cls,
        genomes: np.ndarray,
        parents: np.ndarray | None = None,
        operators: np.ndarray | str = "init",
    ) -> Individuals:
        """Makes a batch of new, unevaluated individuals, as a strategy's ``ask`` does.

        Parameters
        ----------
        genomes : numpy.ndarray
            ``(n, ...)`` genomes.
        parents : numpy.ndarray, optional
            ``(n,)`` or ``(n, 2)`` parent ids; None means no parents.
        operators : numpy.ndarray or str
            One operator name per individual, or one name for all.
        """
        n = len(genomes)
        if parents is None:
            parent_ids = np.full((n, 2), NO_PARENT, dtype=np.int64)
        else:
            parent_ids = np.asarray(parents, dtype=np.int64)
            if parent_ids.ndim == 1:
                parent_ids = np.stack([parent_ids, np.full(n, NO_PARENT)], axis=1)
        if isinstance(operators, str):
            ops = filled(n, operators)
        else:
            ops = np.asarray(operators, dtype=object)
        return cls(genomes=genomes, parents=parent_ids, operators=ops)

    def __len__(self) -> int:
        """The number of individuals."""
        return len(self.genomes)

    @property
    def evaluated(self) -> bool:
        """Whether fitness, descriptors and status are filled in."""
        return self.status is not None

    @cached_property
    def ok(self) -> np.ndarray:
        """``(n,)`` bool mask of individuals whose evaluation succeeded (read-only).

        Computed once per batch (comparing an object array of statuses is not free,
        and the Optimizer, the strategy and callbacks all ask for it).
        """
        if self.status is None:
            raise ValueError("this batch has not been evaluated yet")
        mask = np.asarray(self.status == OK, dtype=bool)
        mask.flags.writeable = False
        return mask

    def with_(self, **columns: Any) -> Individuals:
        """Returns a copy with some columns replaced (the batch itself is immutable)."""
        return replace(self, **columns)

    def take(self, index: np.ndarray | slice) -> Individuals:
        """Returns the rows selected by an integer array, a bool mask or a slice."""
        columns: dict[str, Any] = {
            f.name: getattr(self, f.name)[index]
            for f in fields(self)
            if getattr(self, f.name) is not None and f.name != "info"
        }
        if self.info is not None:
            columns["info"] = {name: column[index] for name, column in self.info.items()}
        return Individuals(**columns)

    @staticmethod
    def concat(batches: list[Individuals]) -> Individuals:
        """Concatenates batches row-wise; a column is kept only if every batch has it.

        ``info`` is kept if any batch has it, NaN rows filling in (:func:`concat_info`).
        """
        if not batches:
            raise ValueError("cannot concatenate an empty list of batches")
        columns: dict[str, Any] = {}
        for f in fields(Individuals)[:-1]:
            values = [getattr(b, f.name) for b in batches]
            if all(v is not None for v in values):
                columns[f.name] = np.concatenate(values)
        info = concat_info([b.info for b in batches], [len(b) for b in batches])
        if info is not None:
            columns["info"] = info
        return Individuals(**columns)

    def to_frame(self, descriptor_names: list[str] | None = None) -> pd.DataFrame:
        """The batch as a DataFrame: one row per individual, one column per field.

        Descriptors are split into one column per descriptor (named by
        ``descriptor_names``, default ``descriptor_0`` ...); parents into ``parent_0``
        and ``parent_1``; genomes are kept, one Python object per row, in ``genome``.
        """
        import pandas as pd
        frame: dict[str, Any] = {}
        if self.ids is not None:
            frame["id"] = self.ids
        frame["parent_0"] = self.parents[:, 0]
        frame["parent_1"] = self.parents[:, 1]
        frame["operator"] = self.operators
        if self.births is not None:
            frame["birth"] = self.births
        if self.fitness is not None:
            frame["fitness"] = self.fitness
        if self.descriptors is not None:
            names = descriptor_names or [
                f"descriptor_{j}" for j in range(self.descriptors.shape[1])
            ]
            for j, name in enumerate(names):
                frame[name] = self.descriptors[:, j]
        if self.status is not None:
            frame["status"] = self.status
        if self.errors is not None:
            frame["error"] = self.errors
        frame["genome"] = object_array(list(self.genomes))
        return pd.DataFrame(frame)
