"""What Foxglove is given: the URDF (checked by pinocchio against the model's own dynamics), the
links' frames on /tf (against pinocchio's forward kinematics of that URDF), the well-known
schemas of the log, and the shipped URDF and layout files (current with their generators)."""
import json

import numpy as np
import orjson
import pinocchio as pin
import pytest

from scara_hil.log import schemas
from scara_hil.model import ScaraModel
from scara_hil.viz.layout import LAYOUT_FILE, layout_json
from scara_hil.viz.urdf import URDF_FILE, experiment_urdf

POSES = [(0.0, 0.0), (0.3, -0.4), (1.2, 2.0), (-2.5, 3.0)]


@pytest.fixture(scope="module")
def robot(paper):
    model = pin.buildModelFromXML(experiment_urdf(paper))
    return model, model.createData()


def _configuration(q):
    """pinocchio's coordinates of two continuous joints: (cos, sin) each."""
    return np.array([np.cos(q[0]), np.sin(q[0]), np.cos(q[1]), np.sin(q[1])])


@pytest.mark.parametrize("q", POSES)
def test_the_urdf_has_the_models_inertia_matrix(paper, robot, q):
    model, data = robot
    inertia = pin.crba(model, data, _configuration(q))
    inertia = np.triu(inertia) + np.triu(inertia, 1).T
    assert np.allclose(inertia, ScaraModel.from_arm(paper.robot).inertia(np.array(q)), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("q", POSES)
def test_tf_frames_compose_to_pinocchios_tool_pose(paper, robot, q):
    model, data = robot
    pin.framesForwardKinematics(model, data, _configuration(q))
    arm = paper.robot
    message = schemas.frame_transforms(123, q, (arm.link1.length, arm.link2.length))
    pose = pin.SE3.Identity()
    for transform, (parent, child) in zip(message["transforms"], zip(schemas.FRAMES, schemas.FRAMES[1:])):
        assert (transform["parent_frame_id"], transform["child_frame_id"]) == (parent, child)
        t, r = transform["translation"], transform["rotation"]
        rotation = pin.Quaternion(r["w"], r["x"], r["y"], r["z"]).toRotationMatrix()
        pose = pose * pin.SE3(rotation, np.array([t["x"], t["y"], t["z"]]))
        expected = data.oMf[model.getFrameId(child)]
        assert np.allclose(pose.translation, expected.translation) and np.allclose(pose.rotation, expected.rotation)


def test_events_are_foxglove_logs_with_their_kind_and_level():
    record = schemas.EventRecord(7, 1_500_000_123, "fault", "stale feedback", {"kind": "stale"})
    [(topic, _, data)] = schemas.encode(record)
    message = orjson.loads(data)
    assert topic == "/events" and schemas.schema(topic)[0] == "foxglove.Log"
    assert message["timestamp"] == {"sec": 1, "nsec": 500_000_123} and message["level"] == 4   # ERROR
    assert message["kind"] == "fault" and message["fields"] == {"kind": "stale"} and message["cycle"] == 7


def test_the_shipped_urdf_and_layout_are_what_their_generators_write(paper):
    assert URDF_FILE.read_text() == experiment_urdf(paper), "run python -m scara_hil.viz.urdf"
    assert LAYOUT_FILE.read_text() == layout_json(), "run python -m scara_hil.viz.layout"
    layout = json.loads(LAYOUT_FILE.read_text())
    text = json.dumps(layout)
    for topic in ("/robot_description", "/joint_states", "/events", "/error.e[1]", "/torque.tau_o[0]",
                  "/learning.tau_o_memory[1]"):
        assert topic in text
