"""scara-hil: the adaptive optimal learning controller of Kuc et al. on a two-joint SCARA."""
from . import _numba_cache

_numba_cache.configure()

__version__ = "0.1.0"
