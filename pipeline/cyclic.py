"""Mechanical test reduction (DESIGN.md's ``pipeline.cyclic``): the pure reductions of
:mod:`pipeline.mechanical.cyclic`, re-exported under their public path.
"""

from pipeline.mechanical.cyclic import *  # noqa: F403 (the names of its __all__)
from pipeline.mechanical.cyclic import __all__  # noqa: F401
