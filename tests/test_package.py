"""What `pip install` gives a user outside the clone: the wheel's own files, run from an empty
folder (its contents on sys.path, not the source tree)."""
import json
import subprocess
import sys
import zipfile

import pytest

from tests.conftest import ROOT


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "-q", "-w", str(out)],
                   check=True, capture_output=True)
    (path,) = out.glob("scara_hil-*.whl")
    return path


def test_the_wheel_carries_the_configurations_drive_files_license_and_type_marker(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for name in ("paper.yaml", "rig-geared.yaml", "rig-socketcan.yaml", "ci-vcan.yaml"):
        assert f"scara_hil/configs/{name}" in names
    for name in ("scara_joint_drive.yaml", "scara_joint_drive.eds", "geared_servo_drive.yaml", "geared_servo_drive.eds"):
        assert f"scara_hil/drivers/{name}" in names
    assert "scara_hil/py.typed" in names and any(n.endswith("licenses/LICENSE") for n in names)
    assert {"scara_hil/viz/scara.urdf", "scara_hil/viz/foxglove_layout.json"} <= names
    assert any(n.startswith("firmware_sim/") for n in names)


def test_from_an_empty_folder_a_bundled_configuration_runs_by_name_and_init_copies_it(wheel, tmp_path):
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    work = tmp_path / "empty"
    work.mkdir()

    def cli(*args):
        return subprocess.run([sys.executable, "-c", "import sys; from scara_hil.cli import main; sys.exit(main())",
                               *args], cwd=work, env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin"},
                              capture_output=True, text=True, timeout=600)
    version = cli("--version")
    assert version.returncode == 0 and version.stdout.startswith("scara-hil ")
    sim = cli("simulate", "paper", "--trials", "2", "--out", "sim", "--no-progress")
    assert sim.returncode == 0, sim.stderr
    assert json.loads((work / "sim" / "summary.json").read_text())["config"].startswith(str(site))
    assert cli("init", "mine").returncode == 0
    copied = cli("simulate", "mine/configs/rig-geared.yaml", "--trials", "1", "--out", "sim2", "--no-progress")
    assert copied.returncode == 0, copied.stderr
    assert (work / "mine" / "drivers" / "geared_servo_drive.eds").exists()
    again = cli("init", "mine")
    assert again.returncode == 2 and "--overwrite" in again.stderr


def test_a_configuration_copied_anywhere_finds_its_drive_files(tmp_path):
    from scara_hil.config import load_experiment

    copy = tmp_path / "paper.yaml"
    copy.write_text((ROOT / "configs" / "paper.yaml").read_text())
    assert load_experiment(copy).bus.drives[0].description.path.name == "scara_joint_drive.yaml"


def test_a_child_process_uses_its_parents_kernel_cache_not_a_folder_inside_it():
    """firmware-sim, the log writer and every test's subprocess inherit NUMBA_CACHE_DIR from a
    process that already named it: appending the kernels' hash again gave each generation a
    cold cache of its own (a full compile per child, half an hour in the vcan stage's VM)."""
    import os

    import scara_hil  # noqa: F401  (names the folder in this process's environment)

    child = subprocess.run([sys.executable, "-c", "import os, scara_hil; print(os.environ['NUMBA_CACHE_DIR'])"],
                           capture_output=True, text=True, check=True, env=dict(os.environ))
    assert child.stdout.strip() == os.environ["NUMBA_CACHE_DIR"]


KERNEL_CALL = """
import numpy as np
from scara_hil.model import dynamics
dynamics.inverse_dynamics(np.ones(10), np.zeros(2), np.ones(2), np.ones(2))
stats = dynamics.inverse_dynamics.stats
print(sum(stats.cache_hits.values()), sum(stats.cache_misses.values()))
"""


def test_a_second_copy_of_the_package_loads_the_kernels_the_first_compiled(tmp_path):
    """A new clone, virtualenv or reinstall has the same sources at another path (or with
    another mtime): its kernels come from the cache, not from a compile of their own."""
    import os
    import shutil

    cache = tmp_path / "cache"
    hits = []
    for copy in ("first", "second"):
        shutil.copytree(ROOT / "src" / "scara_hil", tmp_path / copy / "scara_hil",
                        ignore=shutil.ignore_patterns("__pycache__"))
        env = {**os.environ, "PYTHONPATH": str(tmp_path / copy), "NUMBA_CACHE_DIR": str(cache)}
        child = subprocess.run([sys.executable, "-c", KERNEL_CALL], capture_output=True, text=True, env=env,
                               cwd=tmp_path, timeout=300)
        assert child.returncode == 0, child.stderr
        hits.append(tuple(map(int, child.stdout.split())))
    assert hits == [(0, 1), (1, 0)]          # compiled once, then loaded
