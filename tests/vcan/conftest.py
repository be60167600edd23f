"""tests/vcan/ runs only when asked for (SCARA_HIL_VCAN=<interface>, set by .ci/vcan-stage), and
then the interface must exist: a stage that was asked for never skips silently."""
import os
from pathlib import Path

import pytest


@pytest.fixture(autouse=True, scope="session")
def _interface_is_there():
    channel = os.environ["SCARA_HIL_VCAN"]
    if not Path(f"/sys/class/net/{channel}").exists():
        pytest.fail(f"the vcan stage needs the SocketCAN interface {channel}, and it does not exist")
