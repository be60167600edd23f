"""Shared fixtures: the paper's configuration and helpers to write variants of it."""
import os
from pathlib import Path

import pytest
import yaml

from scara_hil.config import load_experiment

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "configs" / "paper.yaml"
# tests/vcan/ needs a kernel SocketCAN interface: .ci/vcan-stage sets SCARA_HIL_VCAN and runs it.
collect_ignore = [] if os.environ.get("SCARA_HIL_VCAN") else ["vcan"]


@pytest.fixture(scope="session")
def paper():
    return load_experiment(PAPER)


@pytest.fixture
def write_config(tmp_path):
    """Write the paper's configuration with some keys changed; returns its path.

    changes: {"controller.beta": 0.1, "robot.link1.mass": None (delete), ...}
    """
    def write(changes: dict, name: str = "variant.yaml") -> Path:
        data = yaml.safe_load(PAPER.read_text())
        data.setdefault("bus", {}).setdefault("defaults", {})["drive"] = str(ROOT / "drivers" / "scara_joint_drive.yaml")
        for dotted, value in changes.items():
            *parents, leaf = dotted.split(".")
            node = data
            for key in parents:
                node = node[key]
            if value is None:
                del node[leaf]
            else:
                node[leaf] = value
        path = tmp_path / name
        path.write_text(yaml.safe_dump(data))
        return path
    return write
