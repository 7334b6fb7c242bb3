"""Deprecated alias of :mod:`qdmod.run.checkpoint_callback`, where this module moved (qdmod 0.2).

``import qdmod.checkpointer`` gives that module itself, so old imports and pickles work.
"""

import sys

from qdmod.run import checkpoint_callback as _moved

sys.modules[__name__] = _moved
