"""Point numba's on-disk cache at a folder named by a hash of all compiled-kernel sources.

numba keys a cached function on its own file only: when control/law.py changes, the
cached sim/engine.py kernel that calls it is silently reused, stale. Hashing every kernel
source into the cache folder's name makes any edit start a fresh cache.

Inside it, numba would file each kernel under a hash of its source file's absolute path (and,
before 0.61, stamp it with the file's mtime): a second clone, a new virtualenv or a reinstall
compiled everything again (~20 s). The kernels' `njit` here registers PackageLocator first:
files under the kernel's folder inside this package (model/, control/, sim/), stamped with
the file's content. numba's own checks stay: its version and the CPU in each overload's key.
"""
import hashlib
import os
import sys
from pathlib import Path

KERNEL_SOURCES = ("model/dynamics.py", "model/simulated_plant.py", "control/law.py", "sim/engine.py", "trial/columns.py",
                  "trial/spectrum.py")


def configure() -> None:
    if "numba" in sys.modules:
        return  # too late to redirect; numba reads NUMBA_CACHE_DIR once, at import
    here = Path(__file__).parent
    digest = hashlib.sha256()
    for name in KERNEL_SOURCES:
        path = here / name
        if path.exists():
            digest.update(path.read_bytes())
    name = digest.hexdigest()[:16]
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "scara-hil", "numba")
    if Path(base).name != name:         # a child process inherits the folder already named: keep it
        os.environ["NUMBA_CACHE_DIR"] = os.path.join(base, name)


def announce_cold_cache() -> None:
    """A first run compiles every kernel for this machine (~15 s, once): say so rather than sit
    silent. Said while the cache holds no compiled kernel yet, so once."""
    folder = Path(os.environ.get("NUMBA_CACHE_DIR", ""))
    if not folder.name or any(folder.rglob("*.nbi")):
        return
    print("scara-hil: compiling the numerical kernels for this machine and version (once; about 15 s) …",
          file=sys.stderr, flush=True)


def njit(*args, **kwargs):
    """numba.njit, its cache found by PackageLocator (the kernels' modules use this one)."""
    import numba

    _register_locator()
    _answer_blas_probe()
    return numba.njit(*args, **kwargs)


def _answer_blas_probe() -> None:
    """numba's first compile or cache load imports numba.np.arraymath, which asks whether
    scipy's BLAS is there by importing scipy.linalg (~0.2 s), for np.correlate / np.convolve of
    floats alone. The kernels call neither (nor any BLAS: control/law.py's loops), so it is
    told "no" without the import; numba's np.linalg still imports scipy where a kernel used it."""
    if "numba.np.arraymath" in sys.modules or "scipy.linalg" in sys.modules:
        return
    sys.modules["scipy.linalg.cython_blas"] = None      # import → ImportError → _HAVE_BLAS False
    try:
        import numba.np.arraymath  # noqa: F401
    finally:
        del sys.modules["scipy.linalg.cython_blas"]


_registered = False


def _register_locator() -> None:
    global _registered
    if _registered:
        return
    from numba.core import caching, config

    package = Path(__file__).resolve().parent

    class PackageLocator(caching._CacheLocator):
        def __init__(self, py_func, py_file):
            self._py_file = py_file         # numba reads it too, as a str
            self._lineno = py_func.__code__.co_firstlineno
            self._cache_path = os.path.join(config.CACHE_DIR, Path(py_file).resolve().parent.relative_to(package).as_posix())

        def get_cache_path(self):
            return self._cache_path

        def get_source_stamp(self):
            return hashlib.sha256(Path(self._py_file).read_bytes()).hexdigest()

        def get_disambiguator(self):
            return str(self._lineno)

        @classmethod
        def from_function(cls, py_func, py_file):
            if not config.CACHE_DIR or not Path(py_file).resolve().is_relative_to(package):
                return None                 # numba's own locators, as for any other module
            locator = cls(py_func, py_file)
            try:
                locator.ensure_cache_path()
            except OSError:
                return None
            return locator

    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl        # public from numba 0.62
    impl._locator_classes.insert(0, PackageLocator)
    _registered = True
