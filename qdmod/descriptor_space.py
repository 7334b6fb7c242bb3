"""The descriptor space a task declares: bounds, resolution and the grid archive over it."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import DTypeLike

from qdmod.checks import check_int
from qdmod.individuals import Individuals

if TYPE_CHECKING:  # pyribs is imported when an archive is made, not with qdmod
    from ribs.archives import GridArchive
    from ribs.typing import FieldDesc

#: Extra per-elite fields every qdmod archive stores beside the solution. An elite's
#: operator is not one: it follows from its parents
#: (:func:`~qdmod.individuals.operators_from_parents`), and an object field would cost
#: every ``add`` and every draw of parents.
ARCHIVE_FIELDS: FieldDesc = {
    "id": ((), np.int64),
    "parents": ((2,), np.int64),
    "birth": ((), np.int64),
}


def archive_fields(batch: Individuals) -> dict[str, np.ndarray]:
    """The :data:`ARCHIVE_FIELDS` of an evaluated batch, as ``GridArchive.add`` takes them.

    ``archive.add(batch.genomes, batch.fitness, batch.descriptors, **archive_fields(batch))``
    """
    assert batch.ids is not None and batch.births is not None  # an evaluated batch has them
    return {
        "id": batch.ids,
        "parents": batch.parents,
        "birth": batch.births,
    }


@dataclass(frozen=True)
class DescriptorSpace:
    """A box of descriptor values cut into a regular grid of cells.

    Parameters
    ----------
    names : sequence of str
        One name per descriptor, e.g. ``("rect_modules", "servo_modules")``.
    lower, upper : sequence of float
        Bounds of each descriptor; values outside are clipped into the edge cells.
    resolution : sequence of int
        Number of cells along each descriptor.
    reachable : numpy.ndarray, optional
        Bool mask of shape ``resolution`` marking the cells a solution can reach
        (for example 210 of the 400 cells of the robot grid). None: all cells.
    qd_offset : float
        Subtracted from every objective before summing the QD-score (pyribs'
        ``qd_score_offset``); choose it below the worst possible fitness.
    """

    names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    resolution: tuple[int, ...]
    reachable: np.ndarray | None = field(default=None, compare=False)
    qd_offset: float = 0.0

    def __post_init__(self) -> None:
        """Checks the fields and stores them as tuples (the reachable mask as a bool array)."""
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "lower", tuple(float(v) for v in self.lower))
        object.__setattr__(self, "upper", tuple(float(v) for v in self.upper))
        object.__setattr__(self, "resolution", tuple(
            check_int(f"resolution[{i}]", v, 1) for i, v in enumerate(self.resolution)))
        d = len(self.names)
        for name in ("lower", "upper", "resolution"):
            if len(getattr(self, name)) != d:
                raise ValueError(f"{name} has {len(getattr(self, name))} values for {d} names")
        if any(lo >= hi for lo, hi in zip(self.lower, self.upper, strict=True)):
            raise ValueError(f"lower {self.lower} must be below upper {self.upper}")
        if any(r < 1 for r in self.resolution):
            raise ValueError(f"resolution {self.resolution} must be positive")
        if self.reachable is not None:
            mask = np.asarray(self.reachable, dtype=bool)
            if mask.shape != self.resolution:
                raise ValueError(
                    f"reachable has shape {mask.shape}, resolution is {self.resolution}"
                )
            object.__setattr__(self, "reachable", mask)

    @classmethod
    def uniform(
        cls,
        names: Sequence[str],
        lower: float,
        upper: float,
        resolution: int,
        **kwargs: Any,
    ) -> DescriptorSpace:
        """The same bounds and resolution on every descriptor."""
        d = len(names)
        return cls(tuple(names), (lower,) * d, (upper,) * d, (resolution,) * d, **kwargs)

    @property
    def dim(self) -> int:
        """Number of descriptors."""
        return len(self.names)

    @property
    def cells(self) -> int:
        """Number of cells of the grid."""
        return int(np.prod(self.resolution))

    @property
    def reachable_cells(self) -> int:
        """Number of reachable cells (all cells when the task declares no mask)."""
        return self.cells if self.reachable is None else int(self.reachable.sum())

    def make_archive(
        self,
        solution_dim: int | tuple[int, ...],
        solution_dtype: DTypeLike,
        seed: int | None = None,
    ) -> GridArchive:
        """A new, empty ``ribs.archives.GridArchive`` over this space.

        Every archive stores the fields of :data:`ARCHIVE_FIELDS` beside the solution,
        so the elites keep their ids, parents and births.
        """
        from ribs.archives import GridArchive

        return GridArchive(
            solution_dim=solution_dim,
            solution_dtype=solution_dtype,
            dims=self.resolution,
            ranges=list(zip(self.lower, self.upper, strict=True)),
            qd_score_offset=self.qd_offset,
            extra_fields=ARCHIVE_FIELDS,
            seed=seed,
        )
