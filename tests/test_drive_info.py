"""`scara-hil drive-info FILE`: what the host would take from a drive's file, offline, with the
quirks of vendors' files written by the test (no vendor's file is redistributed)."""
import re

import pytest

from scara_hil.cli import main
from tests.conftest import ROOT

DRIVERS = ROOT / "src" / "scara_hil" / "drivers"
EDS = DRIVERS / "scara_joint_drive.eds"


def report(capsys, *argv) -> str:
    assert main(["drive-info", *map(str, argv)]) == 0
    return capsys.readouterr().out


def section(text: str, title: str) -> str:
    return text.split(title, 1)[1].split("\n\n", 1)[0]


def without_object(text: str, index: int) -> str:
    """The EDS with object `index` gone, as a file that leaves a standard object out has it."""
    text = re.sub(rf"\[{index:04X}(sub\w+)?\]\r?\n(.+\r?\n)*\r?\n?", "", text)
    return re.sub(rf"^\d+=0x{index:04X}\r?\n", "", text, flags=re.M)


def test_the_projects_drive_needs_nothing_more(capsys):
    out = report(capsys, DRIVERS / "geared_servo_drive.yaml")
    assert "GX-40 geared servo" in out and "Example Motion GmbH" in out
    roles = section(out, "roles")
    assert "target_torque  0x6071 'Target torque', INTEGER16" in roles and "statusword     0x6041" in roles
    units = section(out, "units")
    assert "0x6076:0 read from the drive (the file's default 500)" in units
    assert "0x6091:1 read from the drive" in units
    assert "CST declared" in section(out, "modes:")
    cyclic = section(out, "cyclic mapping")
    assert "RPDO1, transmission 1, 4 bytes: Target torque 0x6071 (16 bit), Controlword 0x6040 (16 bit)" in cyclic
    assert section(out, "a profile must still supply:").strip() == "nothing"


def test_an_eds_alone_is_read_with_the_cia_402_names(capsys):
    out = report(capsys, EDS, "--node", 5)
    assert "TPDO1: COB-ID 0x185" in section(out, "default mapping")        # $NODEID resolved for node 5
    assert section(out, "a profile must still supply:").strip() == "nothing"


def test_a_file_without_the_rated_torque_says_which_unit_to_give(capsys, tmp_path):
    eds = tmp_path / "no_rated_torque.eds"
    eds.write_text(without_object(EDS.read_text(), 0x6076))
    out = report(capsys, eds)
    assert "0x6076 not in the file: the profile must give units.rated_torque_nm" in section(out, "units")
    assert "units.rated_torque_nm" in section(out, "a profile must still supply:")


def test_vendor_names_for_standard_objects_are_found_by_their_index(capsys, tmp_path):
    eds = tmp_path / "snake_case.eds"
    eds.write_text(EDS.read_text().replace("ParameterName=Target torque", "ParameterName=target_torque")
                   .replace("ParameterName=Controlword", "ParameterName=control_word"))
    out = report(capsys, eds)
    roles = section(out, "roles")
    assert "target_torque  0x6071 'target_torque'" in roles and "controlword    0x6040 'control_word'" in roles
    assert "RPDO1, transmission 1, 4 bytes: control_word 0x6040 (16 bit), target_torque 0x6071" in section(
        out, "cyclic mapping")
    assert section(out, "a profile must still supply:").strip() == "nothing"


def test_a_role_kept_outside_cia_402s_index_is_named_as_the_fix(capsys, tmp_path):
    eds = tmp_path / "manufacturer_index.eds"           # the target torque at 0x2071, under the vendor's name
    eds.write_text(EDS.read_text().replace("[6071]", "[2071]").replace("=0x6071", "=0x2071")
                   .replace("ParameterName=Target torque", "ParameterName=target_torque"))
    out = report(capsys, eds)
    assert "target_torque  not found: no 0x6071, no object named 'Target torque'" in section(out, "roles")
    must = section(out, "a profile must still supply:")
    assert "cyclic.roles.target_torque: no object 0x6071 (Target torque)" in must
    description = tmp_path / "vendor.yaml"           # the fix it names: the role under the vendor's name
    description.write_text(f"eds: {eds.name}\nmode_of_operation: 10\ncyclic:\n  roles: {{target_torque: target_torque}}\n"
                           "  rpdo: [{number: 1, objects: [controlword, target_torque]}]\n"
                           "  tpdo: [{number: 1, objects: [statusword, position]}, {number: 2, objects: [velocity, torque]}]\n")
    fixed = report(capsys, description)
    assert "target_torque  0x2071 'target_torque'" in section(fixed, "roles")
    assert section(fixed, "a profile must still supply:").strip() == "nothing"


def test_supported_modes_without_cst_are_flagged(capsys, tmp_path):
    eds = tmp_path / "no_cst.eds"
    text = EDS.read_text()
    block = re.search(r"\[6502\]\r?\n(.+\r?\n)+", text).group(0)
    eds.write_text(text.replace(block, re.sub(r"DefaultValue=\S+", "DefaultValue=0x5", block)))
    assert "CST NOT declared" in section(report(capsys, eds), "modes:")


@pytest.mark.parametrize("content", ["not an eds at all\n", "[1000]\nParameterName=x\nObjectType=0x7\nDataType=0xZZ\n"])
def test_a_file_that_is_no_eds_is_one_line(tmp_path, capsys, content):
    bad = tmp_path / "drive.eds"
    bad.write_text(content)
    assert main(["drive-info", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("scara-hil: ") and "drive.eds" in err[0]


def test_a_file_without_the_eds_extension_loads(capsys, tmp_path):
    """Vendors ship `.EDS`, `.dcf` or no extension at all; canopen's import_od goes by it."""
    for name in ("DRIVE.EDS", "drive.dcf", "drive-v3"):
        copy = tmp_path / name
        copy.write_bytes(EDS.read_bytes())
        assert section(report(capsys, copy), "a profile must still supply:").strip() == "nothing"
