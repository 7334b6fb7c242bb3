"""Deprecated alias of :mod:`qdmod.run.checkpoint_format`, where this module moved (qdmod 0.2).

``import qdmod.checkpoint`` gives that module itself, so old imports and pickles work.
"""

import sys

from qdmod.run import checkpoint_format as _moved

sys.modules[__name__] = _moved
