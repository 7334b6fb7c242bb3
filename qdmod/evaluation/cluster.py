"""Connecting to an existing Dask cluster by its scheduler's address."""

from __future__ import annotations

from typing import Any

from qdmod.errors import ClusterUnreachableError
from qdmod.optional import require


def connect_scheduler(address: str | None, timeout: float = 30) -> Any:
    """A ``dask.distributed.Client`` of the scheduler at ``address``; None for None.

    Raises
    ------
    qdmod.errors.MissingDependencyError
        dask[distributed] is not installed (``pip install 'qdmod[dask]'``).
    OSError
        The scheduler cannot be reached within ``timeout`` seconds (the message names
        the address).
    """
    if address is None:
        return None
    Client = require("distributed", extra="dask",
                     purpose="evaluating on a Dask cluster").Client

    try:
        return Client(address, timeout=timeout)
    except OSError as exc:
        raise ClusterUnreachableError(
            f"cannot reach the Dask scheduler at {address}: {exc}") from exc
