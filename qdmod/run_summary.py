"""Deprecated alias of :mod:`qdmod.run.summary`, where this module moved (qdmod 0.2).

``import qdmod.run_summary`` gives that module itself, so old imports and pickles work.
"""

import sys

from qdmod.run import summary as _moved

sys.modules[__name__] = _moved
