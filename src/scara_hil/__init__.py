"""scara-hil: the adaptive optimal learning controller of Kuc et al. on a two-joint SCARA."""
from . import _numba_cache

_numba_cache.configure()

__version__ = "0.1.0"
__all__ = ["load_run", "Run"]


def __getattr__(name: str):
    """load_run and Run import pandas: only when a notebook asks for them, never for the CLI."""
    if name in __all__:
        try:
            from .analysis import tables
        except ModuleNotFoundError as exc:
            raise ModuleNotFoundError(f"scara_hil.{name} needs {exc.name}: pip install 'scara-hil[notebook]'") from None
        return getattr(tables, name)
    raise AttributeError(f"module 'scara_hil' has no attribute {name!r}")
