"""One error family: every exception scara-hil defines derives from ScaraHilError, and the CLI
takes each one's exit status from its class (one table, scara_hil.errors)."""
import importlib
import pkgutil

import pytest

import firmware_sim
import scara_hil
from scara_hil import errors
from scara_hil.cli import main

CONTROL_FLOW = {"Terminated"}          # SIGTERM as a BaseException, so no `except Exception` eats it


def _exception_classes():
    for package in (scara_hil, firmware_sim):
        for info in pkgutil.walk_packages(package.__path__, f"{package.__name__}."):
            if info.name.endswith("log.live"):
                continue                    # optional dependencies (foxglove-sdk)
            module = importlib.import_module(info.name)
            for value in vars(module).values():
                if (isinstance(value, type) and issubclass(value, BaseException)
                        and value.__module__ == module.__name__):
                    yield value


def test_every_exception_scara_hil_defines_is_in_the_family():
    classes = list(_exception_classes())
    assert {"ConfigError", "LogError", "DriveError", "DeviceFault", "GridError", "EmulatorProcessError",
            "Terminated"} <= {c.__name__ for c in classes}     # the walk reached every layer
    outside = [c.__qualname__ for c in classes
               if not issubclass(c, errors.ScaraHilError) and c.__name__ not in CONTROL_FLOW]
    assert outside == []


def test_a_device_fault_is_a_fault_with_the_rigs_exit_status():
    fault = errors.DeviceFault("node 1: no heartbeat for 0.300 s", "heartbeat")
    assert isinstance(fault, errors.Fault) and fault.kind == "heartbeat"
    assert fault.stopped_by == "heartbeat: node 1: no heartbeat for 0.300 s"   # as summary.json says it
    assert errors.refusal(fault) == (errors.RIG, "drives not ready: node 1: no heartbeat for 0.300 s")
    assert errors.Fault("sigterm", "SIGTERM received").exit_status == errors.TERMINATED
    assert errors.Fault("interrupt", "Ctrl-C").exit_status == errors.INTERRUPTED


def test_what_is_not_ours_is_a_defect_shown_whole():
    assert errors.refusal(KeyError("x")) is None
    with pytest.raises(ZeroDivisionError):
        errors.refusal(ZeroDivisionError()) or 1 / 0


@pytest.mark.parametrize("argv, status, said", [
    (["simulate", "paper", "--trials", "0"], errors.REFUSED, "configuration refused: "),
    (["sweep", "paper", "--grid", "controller.beta"], errors.REFUSED, "sweep refused: "),
    (["replay"], errors.REFUSED, "give a trial file or run folder"),
])
def test_the_cli_says_a_refusal_in_one_line_with_its_status(argv, status, said, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == status
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and said in err[0]
