"""Deprecated alias of :mod:`qdmod.viewer`; removed in qdmod 0.3.

The old name shadowed the standard library's ``logging`` in tracebacks and in
``from . import logging``.

``import qdmod.logging`` warns once and gives :mod:`qdmod.viewer`'s names; its
submodules (``qdmod.logging.rerun_logger``, ...) are the same module objects as
:mod:`qdmod.viewer`'s, so ``isinstance`` checks and monkeypatching agree.
"""

from __future__ import annotations

import importlib
import sys
import warnings

from qdmod.viewer import *  # noqa: F403
from qdmod.viewer import __all__  # noqa: F401

warnings.warn("qdmod.logging is deprecated and will be removed in qdmod 0.3; "
              "use qdmod.viewer", DeprecationWarning, stacklevel=2)

for _name in ("blueprint", "colours", "heatmap", "lineage_graph", "rerun_logger", "view"):
    sys.modules[f"{__name__}.{_name}"] = importlib.import_module(f"qdmod.viewer.{_name}")
