"""numba's ``njit`` for every compiled kernel of the project, imported only after
numba's cache folder has been pointed at the cache of these sources
(:mod:`hfdlab.sim.kernel_cache`): every kernel module takes ``njit`` from here.
"""

from .kernel_cache import configure

configure()

from numba import njit  # noqa: E402  (after configure: numba reads its cache folder once)

__all__ = ["njit"]
