"""Deprecated alias of :mod:`qdmod.state_encoding`, where this module moved (qdmod 0.2).

``import qdmod.safe_state`` gives that module itself, so old imports and pickles work.
"""

import sys

from qdmod import state_encoding as _moved

sys.modules[__name__] = _moved
