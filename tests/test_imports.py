"""A command imports what it uses: numba's question about scipy's BLAS is answered without
importing scipy.linalg, the figures' matplotlib stays in the drawing workers, and a kernel that
does use np.convolve or a matrix product still computes numpy's answer."""
import json
import subprocess
import sys


def _python(code: str) -> str:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout


def test_simulate_imports_neither_scipy_linalg_nor_matplotlib_in_the_command_itself(tmp_path):
    out = _python(f"""
import json, sys
from scara_hil.cli import main
status = main(["simulate", "paper", "--trials", "2", "--out", {str(tmp_path)!r}, "--no-progress"])
print(json.dumps([status, "scipy.linalg" in sys.modules, "matplotlib" in sys.modules]))
""")
    status, scipy_linalg, matplotlib = json.loads(out.splitlines()[-1])
    assert status == 0 and (tmp_path / "rms_by_trial.png").read_bytes()[:4] == b"\x89PNG"
    assert not scipy_linalg and not matplotlib


def test_with_the_blas_probe_answered_kernels_still_convolve_and_multiply_as_numpy_does():
    out = _python("""
import json, sys
import numpy as np
from scara_hil._numba_cache import njit

convolve = njit(lambda a, b: np.convolve(a, b))
product = njit(lambda a, b: a @ b)
rng = np.random.default_rng(1)
a, b = rng.standard_normal(7), rng.standard_normal(3)
m, n = rng.standard_normal((3, 4)), rng.standard_normal((4, 2))
print(json.dumps([bool(np.allclose(convolve(a, b), np.convolve(a, b))), bool(np.allclose(product(m, n), m @ n))]))
""")
    assert json.loads(out.splitlines()[-1]) == [True, True]
