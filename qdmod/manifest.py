"""Deprecated alias of :mod:`qdmod.run.manifest`, where this module moved (qdmod 0.2).

``import qdmod.manifest`` gives that module itself, so old imports and pickles work.
"""

import sys

from qdmod.run import manifest as _moved

sys.modules[__name__] = _moved
