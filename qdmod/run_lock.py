"""Deprecated alias of :mod:`qdmod.run.lock`, where this module moved (qdmod 0.2).

``import qdmod.run_lock`` gives that module itself, so old imports and pickles work.
"""

import sys

from qdmod.run import lock as _moved

sys.modules[__name__] = _moved
