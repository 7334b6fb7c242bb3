"""Deprecated alias of :mod:`qdmod.run.files`, where this module moved (qdmod 0.2).

``import qdmod.run_files`` gives that module itself, so old imports and pickles work.
"""

import sys

from qdmod.run import files as _moved

sys.modules[__name__] = _moved
