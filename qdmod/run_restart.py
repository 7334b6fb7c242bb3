"""Deprecated alias of :mod:`qdmod.run.restart`, where this module moved (qdmod 0.2).

``import qdmod.run_restart`` gives that module itself, so old imports and pickles work.
"""

import sys

from qdmod.run import restart as _moved

sys.modules[__name__] = _moved
