"""Deprecated alias of :mod:`qdmod.run.result`, where this module moved (qdmod 0.2).

``import qdmod.result`` gives that module itself, so old imports and pickles work.
"""

import sys

from qdmod.run import result as _moved

sys.modules[__name__] = _moved
