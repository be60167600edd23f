"""doctor's interface checks against what the kernel reports for a real CAN controller (here a
fake /sys/class/net and `ip -details -json` output, as a PEAK adapter reports them)."""
import pytest

from scara_hil.app import doctor


@pytest.fixture
def can0(tmp_path, monkeypatch):
    def make(up=True, bitrate=1000000, state="ERROR-ACTIVE", qlen=1000, kind="can"):
        folder = tmp_path / "can0"
        folder.mkdir(exist_ok=True)
        (folder / "flags").write_text("0x40c1\n" if up else "0x80\n")
        (folder / "tx_queue_len").write_text(f"{qlen}\n")
        monkeypatch.setattr(doctor, "SYS_NET", tmp_path)
        monkeypatch.setattr(doctor, "_link_details", lambda channel: {"linkinfo": {
            "info_kind": kind, "info_data": {"state": state, "bittiming": {"bitrate": bitrate}}}})
        return {c.name: c for c in doctor.interface_checks("socketcan", "can0", 1000000)}
    return make


def test_a_ready_interface_passes_every_check(can0):
    checks = can0()
    assert all(c.ok for c in checks.values()), checks
    assert set(checks) == {"interface up", "bitrate", "controller state", "tx queue"}


@pytest.mark.parametrize("change, name, words", [
    ({"up": False}, "interface up", "ip link set can0 up"),
    ({"bitrate": 500000}, "bitrate", "type can bitrate 1000000"),
    ({"state": "ERROR-PASSIVE"}, "controller state", "error-passive"),
    ({"state": "BUS-OFF"}, "controller state", "restart"),
    ({"qlen": 10}, "tx queue", "txqueuelen 1000"),
])
def test_each_problem_fails_its_check_and_says_what_to_do(can0, change, name, words):
    checks = can0(**change)
    assert not checks[name].ok and words in checks[name].detail
    assert all(c.ok for n, c in checks.items() if n != name)


def test_a_missing_interface_says_how_to_get_one(tmp_path, monkeypatch):
    monkeypatch.setattr(doctor, "SYS_NET", tmp_path)
    (check,) = doctor.interface_checks("socketcan", "can7", 1000000)
    assert not check.ok and "can7 does not exist" in check.detail and "type vcan" in check.detail


def test_timing_says_what_of_a_lab_pc_set_up_the_machine_has(tmp_path, monkeypatch):
    """A PREEMPT_RT kernel with CPUs 2-3 isolated and the performance governor, as README
    "Timing" sets a lab PC up, and a loop asking for SCHED_FIFO 80 on CPU 3."""
    from types import SimpleNamespace

    cpu = tmp_path / "devices" / "system" / "cpu"
    (cpu / "cpu0" / "cpufreq").mkdir(parents=True)
    (cpu / "isolated").write_text("2-3\n")
    (cpu / "cpu0" / "cpufreq" / "scaling_governor").write_text("performance\n")
    (cpu.parent / "clocksource" / "clocksource0").mkdir(parents=True)
    (cpu.parent / "clocksource" / "clocksource0" / "current_clocksource").write_text("tsc\n")
    (tmp_path / "kernel").mkdir()
    (tmp_path / "kernel" / "realtime").write_text("1\n")
    monkeypatch.setattr(doctor, "SYS_CPU", cpu)
    monkeypatch.setattr(doctor, "SYS_KERNEL", tmp_path / "kernel")
    check = doctor.timing_check(SimpleNamespace(rt_priority=80, rt_cpu=3, rt_lock_memory=True))
    assert check.ok and check.name == "timing (information)"
    for words in ("kernel PREEMPT_RT", "isolated CPUs 2-3", "SCHED_FIFO 80, CPU 3, mlockall", "timer slack 1 ns",
                  "governor performance", "clock source tsc"):
        assert words in check.detail, check.detail
