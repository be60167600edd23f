"""A lab rig as configuration: vendor drives with their own EDS, mapping and motor-side units
(configs/rig-geared.yaml), each bad description refused before anything is enabled, and the
PDO configuration as it reaches the drive."""
import math
from dataclasses import replace
import time

import numpy as np
import pytest
import yaml

from scara_hil.can.dbc import cyclic_database
from scara_hil.can.drive_client import DriveClient
from scara_hil.config import ConfigError, load_experiment
from scara_hil.device import DeviceFault
from scara_hil.drive.cia402 import State
from scara_hil.loop.cycles import run_trials
from scara_hil.trial.columns import PEAK_TAU, SATURATED
from tests.conftest import ROOT

GEARED = ROOT / "configs" / "rig-geared.yaml"


@pytest.fixture(scope="module")
def geared():
    return load_experiment(GEARED)


def test_the_host_reads_each_drives_units_and_sees_the_arm_in_joint_units(rig, geared):
    """Motor-side wire values (4096-count encoders behind 50:1 and 100:1, joint 2 reversed,
    encoder zeros off the joint zero) come out as the emulated arm's true joint state."""
    r = rig(geared)
    r.device.open()
    one, two = (d.scaling for d in r.device.drives)
    assert (one.gear_ratio, one.sign, one.zero_counts, one.counts_per_rev) == (50, 1, -20000, 4096)
    assert (two.gear_ratio, two.sign, two.zero_counts, two.rated_torque_nm) == (100, -1, 150000, 0.2)
    state = r.device.read_state()
    truth = r.emulator.physics.state
    resolution = np.array([d.scaling.joint_resolution()[0] for d in r.device.drives])
    assert np.all(np.abs(state.q - truth[:2]) <= resolution) and np.allclose(truth[:2], [0.3, -0.4])
    raw = [r.emulator.drives[j].value(0x6064) for j in range(2)]
    assert raw[1] == 150000 + round(-1 * -0.4 * 100 * 4096 / (2 * math.pi))   # reversed, off zero


def test_a_joint_torque_reaches_the_plant_with_the_gear_and_the_mounting_sign(rig, geared):
    r = rig(geared)
    r.device.open()
    r.device.arm()
    r.device.exchange(np.array([40.0, -6.0]))    # applied from the next SYNC on (CST)
    r.device.exchange(np.array([40.0, -6.0]))
    applied = r.emulator.applied
    steps = np.array([d.scaling.joint_resolution()[1] for d in r.device.drives])
    assert np.all(np.abs(applied - [40.0, -6.0]) <= steps / 2)
    wire = [d.applied_torque for d in r.emulator.drives]
    assert wire == [round(40.0 / 50 / 0.5 * 1000), round(6.0 / 100 / 0.2 * 1000)]   # joint 2's motor turns the other way
    r.device.disarm()


def test_the_mapping_is_configured_through_canopens_pdo_api_and_honoured_by_the_drive(rig, geared):
    """What reaches the drive: each PDO disabled (COB-ID bit 31) while its mapping is written,
    the configured objects in order, synchronous, the others disabled, and the sdo: writes."""
    r = rig(geared)
    drive = r.emulator.drives[0]
    writes = []
    drive.node.add_write_callback(lambda index, subindex, od, data: writes.append(
        (index, subindex, int.from_bytes(data, "little"))))
    r.device.open()
    cob = {}
    for index, subindex, value in writes:
        if 0x1400 <= index <= 0x1403 or 0x1800 <= index <= 0x1803:
            if subindex == 1:
                cob[index] = value
        elif 0x1600 <= index <= 0x1603 or 0x1A00 <= index <= 0x1A03:
            comm = index - 0x200
            assert cob[comm] & 0x80000000, f"0x{index:04X} written while its PDO was valid"
    def mapping(base):
        return [drive.value(base, s) for s in range(1, drive.value(base, 0) + 1)]
    assert mapping(0x1600) == [0x60710010, 0x60400010]
    assert mapping(0x1A00) == [0x60410010, 0x60640020, 0x60770010] and mapping(0x1A01) == [0x606C0020]
    assert [drive.value(0x1800 + n, 1) & 0x80000000 for n in range(4)] == [0, 0, 0x80000000, 0x80000000]
    assert drive.value(0x1800, 2) == drive.value(0x1400, 2) == 1
    assert (drive.value(0x605A), drive.value(0x6087)) == (2, 200000)
    assert drive.value(0x6072) == round(400 / 50 / 0.5 * 1000)          # the joint limit, motor-side


def test_the_cyclic_path_decodes_the_vendors_mapping_by_role(rig, geared):
    r = rig(geared)
    r.device.open()
    r.device.arm()
    state = r.device.exchange(np.zeros(2))
    assert not state.stale and np.allclose(state.q, r.emulator.physics.state[:2], atol=1e-4)
    r.device.disarm()


# -- bad descriptions, each refused before anything is enabled, in one line -------------------
def write_geared(tmp_path, edit):
    data = yaml.safe_load(GEARED.read_text())
    data["extends"] = str(ROOT / "configs" / "paper.yaml")
    data["bus"]["defaults"]["drive"] = str(ROOT / "drivers" / "geared_servo_drive.yaml")
    edit(data["bus"])
    path = tmp_path / "rig.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def tpdo(*objects, number=1):
    return {"tpdo": [{"number": number, "objects": list(objects)}, {"number": 2, "objects": ["Actual velocity"]}]}


@pytest.mark.parametrize("edit, message", [
    (lambda bus: bus["joints"][0].update(cyclic=tpdo("Statusword", "Position actual value", "Torque demand")),
     r"bus\.joints\[0\]\.cyclic\.tpdo\[0\]\.objects: node 5: no object .*Torque demand.* in geared_servo_drive\.eds"),
    (lambda bus: bus["joints"][1].update(cyclic=tpdo("Statusword", "Position actual value", "Actual torque",
                                                     "Modes of operation display")),
     r"bus\.joints\[1\]\.cyclic\.tpdo\[0\]\.objects: node 6: PDO of 9 bytes exceeds 8.*split it over two TPDOs"),
    (lambda bus: bus["defaults"].update(cyclic=tpdo("Statusword", "Actual torque")),
     r"bus\.joints\[0\]\.cyclic\.tpdo: node 5: maps no Position actual value: the loop reads it every cycle"),
    (lambda bus: bus["joints"][1].update(units={"gear_ratio": 0}),
     r"bus\.joints\[1\]\.units\.gear_ratio: must be positive, got 0"),
    (lambda bus: bus["defaults"].update(sdo=[{"index": 0x2001, "subindex": 0, "value": 1}]),
     r"bus\.joints\[0\]\.sdo\[0\]\.index: node 5: no object 0x2001:0 in its EDS"),
    (lambda bus: bus["joints"][0].update(node_id=6),
     r"bus\.joints: both joints have node id 6"),
])
def test_a_bad_description_is_refused_at_load_naming_node_object_and_fix(tmp_path, edit, message):
    with pytest.raises(ConfigError, match=message) as refused:
        load_experiment(write_geared(tmp_path, edit))
    assert "\n" not in str(refused.value)


def refused_at_start(r) -> str:
    with pytest.raises(DeviceFault) as refused:
        r.device.open()
    assert [d.state for d in r.emulator.drives] == [State.SWITCH_ON_DISABLED] * 2    # nothing enabled
    assert all(d.counters["rpdo"] == 0 for d in r.emulator.drives)
    assert "\n" not in str(refused.value)
    return str(refused.value)


def test_a_drive_that_aborts_an_sdo_write_is_refused_before_anything_is_enabled(rig, tmp_path):
    exp = load_experiment(write_geared(tmp_path, lambda bus: bus["joints"][1].update(
        sdo=[{"index": 0x6060, "subindex": 0, "value": 4}])))          # torque profile mode: not supported
    message = refused_at_start(rig(exp))
    assert message.startswith("joint 2 (node 6): writing 0x6060:0 (Modes of operation) = 4 was refused")


def test_a_drive_of_another_identity_is_refused_before_anything_is_enabled(rig, tmp_path):
    exp = load_experiment(write_geared(tmp_path, lambda bus: bus["defaults"].update(
        identity={"vendor_id": 0x2A5, "product_code": 0x4741})))
    assert "joint 1 (node 5) has the wrong identity: vendor 0x2A5, product 0x4740" in refused_at_start(rig(exp))


def test_a_gear_ratio_of_zero_read_from_the_drive_is_refused(rig, geared, monkeypatch):
    r = rig(geared)
    read = DriveClient.read
    monkeypatch.setattr(DriveClient, "read", lambda self, index, subindex=0: 0 if (  # a drive whose 0x6091:1 is 0
        self.node_id, index, subindex) == (6, 0x6091, 1) else read(self, index, subindex))
    assert ("joint 2 (node 6): unusable units (gear_ratio must be positive, got 0); check 0x6076/0x608F/0x6091 "
            "or give units: in its profile") in refused_at_start(r)


def test_the_dbc_decodes_a_tpdo_to_joint_units(rig, geared):
    """`scara-hil dbc --units-from-drives`: cantools decodes the wire's TPDO1 to the joint's rad and N·m."""
    r = rig(geared)
    r.device.open()
    database = cyclic_database(r.experiment.bus.drives, [d.scaling for d in r.device.drives])
    again = type(database)()
    again.add_dbc_string(database.as_dbc_string())
    two = r.device.drives[1].scaling
    frame = r.experiment.bus.drives[1].description.tpdos[0].layout.pack(0x0237, two.position_to_wire(-0.4),
                                                                        two.torque_to_wire(5.0))
    decoded = again.decode_message(0x186, frame)
    assert decoded["j2_position"] == pytest.approx(-0.4, abs=two.joint_resolution()[0])
    assert decoded["j2_torque"] == pytest.approx(5.0, abs=two.joint_resolution()[1])


# -- what a user sees before anything moves --------------------------------------------------
def test_doctor_reports_each_joints_units_and_the_approach_it_would_make(capsys):
    from scara_hil.cli import main

    assert main(["doctor", str(GEARED)]) == 0
    out = capsys.readouterr().out
    assert "[ok] units of joint 2 (node 6): rated 0.2 N·m × gear 100 = 0.02 N·m per ‰ at the joint" in out
    assert "polarity -1; joint zero at 150000 increments" in out
    assert "[ok] torque limits: joint 1 (node 5) 400 N·m, joint 2 (node 6) 200 N·m" in out
    assert "[ok] approach: approach from [0.3, -0.4] rad to [0.0, 0.0] rad in 3.00 s" in out


def test_a_dry_run_plans_the_approach_but_moves_nothing(capsys):
    from scara_hil.cli import main

    assert main(["run", str(GEARED), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "approach from [0.3, -0.4] rad" in out and "operation enabled" in out


def test_the_dbc_command_writes_every_cyclic_frame(tmp_path, geared):
    from cantools.database import load_file

    from scara_hil.cli import main

    assert main(["dbc", str(GEARED), "--out", str(tmp_path / "rig.dbc")]) == 0
    database = load_file(tmp_path / "rig.dbc")
    assert sorted(m.frame_id for m in database.messages) == [0x80, 0x185, 0x186, 0x205, 0x206, 0x285, 0x286]
    rpdo = database.get_message_by_frame_id(0x205)
    assert rpdo.encode({"j1_target_torque": -5, "j1_controlword": 0x0F}) == b"\xfb\xff\x0f\x00"   # vendor order


def test_a_tpdo_past_the_synchronous_window_is_discarded_not_sent_late(rig, geared):
    """The host sets 0x1007 to its feedback wait; a SYNC the drive gets to only after that (a
    stalled drive) sends no TPDO, so the host can never take last period's state for this one's."""
    r = rig(geared)
    r.device.open()
    r.device.arm()
    window = r.experiment.bus.feedback_timeout
    assert [d.value(0x1007) for d in r.emulator.drives] == [round(window * 1e6)] * 2
    sent = [d.counters["tpdo"] for d in r.emulator.drives]
    r.emulator._on_sync(0x80, b"", time.time() - 2 * window)          # processed two windows after it was sent
    assert [d.counters["tpdo"] for d in r.emulator.drives] == sent
    assert [d.counters["tpdo_outside_window"] for d in r.emulator.drives] == [1, 1]
    r.emulator._on_sync(0x80, b"", time.time())                       # in time: sent
    assert [d.counters["tpdo"] for d in r.emulator.drives] == [n + 2 for n in sent]   # TPDO1 and TPDO2 each
    r.device.disarm()


def keeping(paper, policy: str, held=(300, 20000)):
    """The paper's rig whose drives keep 0x6072 = held ‰ in their own memory (a lab's
    commissioning, through every reset), the profile's max_torque policy set."""
    bus = paper.bus
    drives = tuple(replace(p, max_torque=policy) for p in bus.drives)
    return paper.with_plant(bus=replace(bus, drives=drives, emulator=replace(bus.emulator, max_torque=held)))


def test_a_lower_max_torque_the_drive_holds_is_kept_and_the_loop_limits_at_it(rig, paper):
    """keep_lower: joint 1's drive holds 300 ‰ (30 N·m of its 100 N·m motor) against the run's
    400 N·m: kept, not raised; joint 2's holds more than the run's, so the run's is written. The
    loop's guard then clamps joint 1 at 30 N·m (trial 1 asks ~49): what is sent, the motor gives."""
    experiment = replace(keeping(paper, "keep_lower"), trials=1)
    r = rig(experiment)
    r.device.open()
    one, two = r.emulator.drives
    assert one.value(0x6072) == 300
    assert two.value(0x6072) == two.scaling.torque_limit_to_wire(float(paper.torque_limit[1]))
    assert r.device.torque_limit.tolist() == pytest.approx([30.0, float(paper.torque_limit[1])])
    r.device.close()
    records = []
    result = run_trials(experiment, rig(experiment).device, 1, pace=False, on_trial=records.append)
    assert result.fault is None and len(records) == 1
    peak, saturated = records[0].metrics[PEAK_TAU:PEAK_TAU + 2], records[0].metrics[SATURATED]
    assert peak[0] == pytest.approx(30.0) and saturated > 0


def test_by_default_the_runs_torque_limit_is_written_whatever_the_drive_held(rig, paper):
    r = rig(keeping(paper, "write"))
    r.device.open()
    written = r.device.drives[0].scaling.torque_limit_to_wire(float(paper.torque_limit[0]))
    assert r.emulator.drives[0].value(0x6072) == written == 4000
    assert r.device.torque_limit.tolist() == pytest.approx(paper.torque_limit.tolist())
