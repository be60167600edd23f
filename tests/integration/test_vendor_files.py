"""Drives from vendors' files, quirks and all: each quirk written by the test into a copy of the
project's EDS (no vendor's file is redistributed), described as a lab would describe it, loaded,
and emulated by firmware_sim from that same file; the host starts it (units read, mapping
written, CST), enables it and drives torque through it to the plant."""
import re
from dataclasses import dataclass

import numpy as np
import pytest

from scara_hil.app.drive_info import drive_info
from scara_hil.cli import main
from scara_hil.config import load_experiment
from scara_hil.drive.cia402 import State
from scara_hil.drive.description import DescriptionError, DriveDescription
from tests.conftest import ROOT

DRIVERS = ROOT / "src" / "scara_hil" / "drivers"
EDS = (DRIVERS / "scara_joint_drive.eds").read_text()
MAPPING = ("  rpdo: [{number: 1, objects: [controlword, target_torque]}]\n"
           "  tpdo: [{number: 1, objects: [statusword, position]}, {number: 2, objects: [velocity, torque]}]\n")
RATED_MNM = 3001        # the motor's rated torque where a manufacturer object keeps it


def without(text: str, index: int) -> str:
    """The EDS with object `index` gone (its sections and its line in the object lists)."""
    text = re.sub(rf"\[{index:04X}(sub\w+)?\]\r?\n(.+\r?\n)*\r?\n?", "", text)
    return re.sub(rf"^\d+=0x{index:04X}\r?\n", "", text, flags=re.M)


def with_manufacturer_rated_torque(text: str) -> str:
    """0x6076 gone, the rated torque (mN·m) in the vendor's record 0x3001, sub 5."""
    subs = "".join(f"\n[3001sub{s}]\nParameterName=Motor data {s}\nObjectType=0x7\nDataType=0x0007\n"
                   f"AccessType=rw\nDefaultValue=0\nPDOMapping=0\n" for s in range(1, 6))
    record = ("\n[ManufacturerObjects]\nSupportedObjects=1\n1=0x3001\n\n[3001]\nParameterName=Motor data\n"
              "ObjectType=0x9\nSubNumber=6\n\n[3001sub0]\nParameterName=Highest sub-index supported\n"
              "ObjectType=0x7\nDataType=0x0005\nAccessType=ro\nDefaultValue=5\nPDOMapping=0\n" + subs)
    return without(text, 0x6076) + record


@dataclass(frozen=True)
class Quirk:
    name: str
    edit: object                    # EDS text -> EDS text
    file: str = "vendor.eds"
    roles: str = ""                 # the description's cyclic.roles, if it needs one
    units: str = ""                 # the profiles' units:, if they need one
    joints: str = ""                # bus.joints, with what differs per joint


QUIRKS = [
    Quirk("standard objects under the vendor's names", lambda t: t.replace(
        "ParameterName=Target torque", "ParameterName=target_torque").replace(
        "ParameterName=Controlword", "ParameterName=control_word")),
    Quirk("a role at a manufacturer index, named in roles:", lambda t: t.replace("[6071]", "[2071]").replace(
        "=0x6071", "=0x2071").replace("ParameterName=Target torque", "ParameterName=target_torque"),
        roles="  roles: {target_torque: target_torque}\n"),
    Quirk("counts in hex", lambda t: re.sub(r"SupportedObjects=(\d+)",
                                            lambda m: f"SupportedObjects=0x{int(m[1]):X}", t)),
    Quirk("access types in upper case", lambda t: re.sub(r"AccessType=(\w+)", lambda m: f"AccessType={m[1].upper()}", t)),
    Quirk("object types in decimal", lambda t: re.sub(r"ObjectType=0x(\w+)", lambda m: f"ObjectType={int(m[1], 16)}", t)),
    Quirk("EDSVersion=402", lambda t: t.replace("EDSVersion=4.0", "EDSVersion=402")),
    Quirk("mapping sub 0 without a default", lambda t: re.sub(
        r"(\[1[6A]0\dsub0\][^\[]*?)DefaultValue=[^\n]*\n", r"\1", t)),
    Quirk("0x608F's subs as INTEGER32", lambda t: re.sub(r"(\[608Fsub[12]\][^\[]*?DataType=)0x0007", r"\g<1>0x0004", t)),
    Quirk("0x60B2 (torque offset) as INTEGER32", lambda t: t + (
        "\n[60B2]\nParameterName=Torque offset\nObjectType=0x7\nDataType=0x0004\nAccessType=rw\nDefaultValue=0\n"
        "PDOMapping=1\n")),
    Quirk("0x6502 without a default", lambda t: re.sub(r"(\[6502\][^\[]*?)DefaultValue=[^\n]*\n", r"\1", t)),
    Quirk("a default mapping without torque, TPDOs on transmission 255", lambda t: re.sub(
        r"(\[1A01sub0\][^\[]*?DefaultValue=)2", r"\g<1>1", re.sub(r"(\[180\dsub2\][^\[]*?DefaultValue=)1\b",
                                                                r"\g<1>255", t))),
    Quirk("no 0x6076: the rated torque in a manufacturer object", with_manufacturer_rated_torque,
          units='units: {rated_torque_nm: "0x3001:5"}'),
    Quirk("no 0x6076: the rated torque given by the profile", lambda t: without(t, 0x6076),   # the motors' own
          joints="  joints: [{node_id: 1, units: {rated_torque_nm: 100}}, {node_id: 2, units: {rated_torque_nm: 20}}]\n"),
    Quirk("a file without an extension", lambda t: t, file="JOINT_DRIVE"),
    Quirk("a DCF beside the EDS", lambda t: t.replace("[DeviceInfo]", "[DeviceComissioning]\nNodeID=1\n"
                                                      "Baudrate=1000\n\n[DeviceInfo]"), file="vendor.dcf"),
]


def vendor_rig(tmp_path, quirk: Quirk):
    """The quirk's file, its description and a configuration of the paper's experiment on it."""
    (tmp_path / quirk.file).write_text(quirk.edit(EDS))
    (tmp_path / "vendor.yaml").write_text(f"eds: {quirk.file}\nmode_of_operation: 10\ncyclic:\n{quirk.roles}{MAPPING}")
    config = tmp_path / "vendor-rig.yaml"
    config.write_text("extends: paper\nbus:\n  channel: vendor-quirk\n  defaults:\n    drive: vendor.yaml\n"
                      f"    {quirk.units}\n{quirk.joints}")
    return config


@pytest.mark.parametrize("quirk", QUIRKS, ids=[q.name for q in QUIRKS])
def test_a_vendors_file_loads_maps_converts_units_and_drives_the_emulated_drive_in_cst(rig, tmp_path, quirk):
    experiment = load_experiment(vendor_rig(tmp_path, quirk), figure_runs=False)
    description = DriveDescription.load(tmp_path / "vendor.yaml")
    assert sorted(description.roles.values()) == sorted(
        ["controlword", "target_torque", "statusword", "position", "velocity", "torque"])
    must = "\n".join(drive_info(tmp_path / "vendor.yaml")).split("a profile must still supply:")[1]
    assert must.strip() == "nothing" if "0x6076" not in quirk.name else "units.rated_torque_nm" in must
    r = rig(experiment)
    r.device.open()                          # boot, identity, units, mode, mapping: all read back
    emulated = experiment.bus.emulator
    for drive, rated in zip(r.device.drives, emulated.rated_torque):
        assert drive.scaling.rated_torque_nm == pytest.approx(rated)
    assert [d.value(0x6060) for d in r.emulator.drives] == [10, 10]
    r.device.arm()
    torque = np.array([3.0, -1.5])
    for _ in range(2):                       # CST: applied from the SYNC after the command
        state = r.device.exchange(torque)
    steps = np.array([d.scaling.joint_resolution()[1] for d in r.device.drives])
    assert not state.stale and np.all(np.abs(r.emulator.applied - torque) <= steps / 2)
    assert np.allclose(state.tau, r.emulator.applied, atol=steps.max())
    r.device.disarm()


def test_the_emulated_drive_keeps_its_rated_torque_where_its_file_does(rig, tmp_path):
    """An EDS without 0x6076: the emulated motor's rated torque is in the manufacturer object the
    profile names, and the host reads it from there (0x3001:5 in mN·m)."""
    quirk = next(q for q in QUIRKS if "manufacturer object" in q.name)
    experiment = load_experiment(vendor_rig(tmp_path, quirk), figure_runs=False)
    r = rig(experiment)
    r.device.open()
    stored = [d.value(0x3001, 5) for d in r.emulator.drives]
    assert stored == [round(t * 1000) for t in experiment.bus.emulator.rated_torque]
    assert 0x6076 not in r.emulator.drives[0].node.object_dictionary


def test_drive_info_reads_the_same_from_a_live_drive_by_sdo(rig, paper, capsys):
    """The emulated drives answer on a private virtual channel: identity, units, modes and the
    mapping they hold, each as the drive answers it; a node nobody answers for is one line."""
    r = rig(paper)
    channel = r.experiment.bus.channel
    args = [str(DRIVERS / "scara_joint_drive.yaml"), "--interface", "virtual", "--channel", channel]
    assert main(["drive-info", *args, "--node", "2"]) == 0
    live = capsys.readouterr().out.split("live (node 2 on virtual:")[1]
    drive = r.emulator.drives[1]
    assert f"vendor 0x{drive.value(0x1018, 1):X}, product 0x{drive.value(0x1018, 2):X}" in live
    assert f"rated_torque_nm  0x6076: {round(paper.bus.emulator.rated_torque[1] * 1000)}" in live     # mN·m
    assert f"counts_per_rev   0x608F: {paper.bus.emulator.encoder_counts[1]} / 1" in live
    assert "0x6502 supported modes 0x200: [10]; CST supported" in live
    assert "RPDO1: COB-ID 0x202, transmission 1: Controlword 0x6040, Target torque 0x6071" in live
    assert main(["drive-info", *args, "--node", "9"]) == 0
    assert "live: no answer from node 9 on virtual:" in capsys.readouterr().out


def test_the_drives_own_watchdog_is_written_where_its_description_names_it(rig, tmp_path):
    """A vendor's SYNC/RPDO watchdog in its own object and unit (0x2100, ms): the host writes
    safety.drive_sync_timeout there, and the emulated drive times its watchdog by what it was
    written, not by the configuration. Its watchdog is called at chosen times around a 5 s
    timeout (the drive's own thread, on the wall clock, would need a 5 s stall to act first)."""
    (tmp_path / "vendor.eds").write_text(EDS + "\n[2100]\nParameterName=Communication watchdog\nObjectType=0x7\n"
                                         "DataType=0x0006\nAccessType=rw\nDefaultValue=0\nPDOMapping=0\n")
    (tmp_path / "vendor.yaml").write_text("eds: vendor.eds\nmode_of_operation: 10\nwatchdog: {object: 0x2100, unit: ms}\n"
                                          f"cyclic:\n{MAPPING}")
    config = tmp_path / "vendor-rig.yaml"
    config.write_text("extends: paper\nsafety: {drive_sync_timeout: 5.0, host_heartbeat_ms: 0}\n"   # its watch off:
                      "bus:\n  channel: vendor-watchdog\n"      # at the times chosen below it would be lost too
                      "  defaults: {drive: vendor.yaml}\n")
    experiment = load_experiment(config, figure_runs=False)
    r = rig(experiment)
    r.device.open()
    drive = r.emulator.drives[0]
    assert drive.value(0x2100) == 5000 and drive.sync_timeout(99.0) == pytest.approx(5.0)
    assert drive.consumer_time == 0
    r.device.arm()
    r.device.exchange(np.zeros(2))
    r.device.exchange(np.zeros(2))
    with r.emulator._lock:                       # the emulator's own watchdog thread holds it too
        last = drive.last_sync
        drive.watchdog(last + 4.0, drive.sync_timeout(99.0), experiment.sample_period)
        assert drive.state is State.OPERATION_ENABLED
        drive.watchdog(last + 6.0, drive.sync_timeout(99.0), experiment.sample_period)
        assert drive.state is not State.OPERATION_ENABLED and drive.error_code == 0x8250


def test_a_watchdog_object_the_eds_lacks_is_refused_at_load(tmp_path):
    (tmp_path / "vendor.eds").write_text(EDS)
    (tmp_path / "vendor.yaml").write_text("eds: vendor.eds\nmode_of_operation: 10\nwatchdog: {object: 0x2100, unit: ms}\n"
                                          f"cyclic:\n{MAPPING}")
    with pytest.raises(DescriptionError, match="watchdog.object: no object 0x2100 in vendor.eds"):
        DriveDescription.load(tmp_path / "vendor.yaml")
