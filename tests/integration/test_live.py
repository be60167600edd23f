"""`run --live`: a real WebSocket client speaking Foxglove's protocol subscribes to the live
server and receives the running trials' messages, the same bytes the MCAP log keeps."""
from dataclasses import replace

import orjson
import pytest

from scara_hil.app.run import run_and_report
from scara_hil.log import LogError, read_trial, trial_files
from scara_hil.log.live import LiveServer
from tests.foxglove_client import FoxgloveClient

TOPICS = ("/joint_state", "/joint_states", "/tf", "/events", "/robot_description")


@pytest.fixture
def live():
    with LiveServer(0) as server:
        yield server


def test_a_foxglove_client_receives_the_running_trials_as_logged(paper, live, tmp_path):
    client = FoxgloveClient(live.url, TOPICS)
    client.start()
    assert client.subscribed.wait(10), "the server never advertised the log's channels"
    schemas = {c["topic"]: c["schemaName"] for c in client.advertised.values()}
    assert schemas["/joint_states"] == "foxglove.JointStates" and schemas["/tf"] == "foxglove.FrameTransforms"
    assert schemas["/events"] == "foxglove.Log"
    run_and_report(replace(paper, trials=3), tmp_path, live=live)
    client.stop.set()
    client.join(5)

    logged = {}
    for path in trial_files(tmp_path):
        log = read_trial(path)
        logged.update({m["cycle"]: m for m in log.messages["/joint_state"]})
    received = [orjson.loads(data) for _, data in client.received["/joint_state"]]
    assert len(received) > 0.9 * len(logged)             # a live client on loopback keeps up
    assert {m["cycle"] for m in received} & set(range(400, 800))   # trial 2, while it ran
    for message in received:
        assert message == logged[message["cycle"]]
    states = [orjson.loads(data) for _, data in client.received["/joint_states"]]
    by_cycle = {m["cycle"]: m for m in states}
    for message in received[::50]:
        joints = by_cycle[message["cycle"]]["joints"]
        assert [j["name"] for j in joints] == ["joint1", "joint2"]
        assert [j["position"] for j in joints] == message["q"]
    assert client.received["/tf"] and client.received["/robot_description"]
    assert b"<robot" in client.received["/robot_description"][0][1]
    events = [orjson.loads(data) for _, data in client.received["/events"]]
    assert any(e["kind"] == "disarmed" and e["level"] == 2 and e["message"] for e in events)


def test_a_port_in_use_is_refused_in_plain_words(live):
    with pytest.raises(LogError, match=f"cannot serve the live view on 127.0.0.1:{live.port}"):
        LiveServer(live.port)


def test_live_without_the_log_is_refused(capsys):
    from scara_hil.cli import main
    assert main(["run", "paper", "--trials", "1", "--no-log", "--live", "0", "--no-progress"]) == 2
    assert "--live serves the log's channels: drop --no-log" in capsys.readouterr().err
