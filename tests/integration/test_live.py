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
    with LiveServer(0, backlog=100_000) as server:     # room for the whole run: nothing is dropped
        yield server


def test_a_foxglove_client_receives_the_running_trials_as_logged(paper, live, tmp_path):
    client = FoxgloveClient(live.url, TOPICS)
    client.start()
    assert client.subscribed.wait(10), "the server never advertised the log's channels"
    schemas = {c["topic"]: c["schemaName"] for c in client.advertised.values()}
    assert schemas["/joint_states"] == "foxglove.JointStates" and schemas["/tf"] == "foxglove.FrameTransforms"
    assert schemas["/events"] == "foxglove.Log"
    # unpaced: no deadline, so a busy machine cannot turn the run into a stale-cycle fault
    run_and_report(replace(paper, trials=3), tmp_path, pace=False, live=live)
    logged = {}
    for path in trial_files(tmp_path):
        log = read_trial(path)
        logged.update({m["cycle"]: m for m in log.messages["/joint_state"]})
    assert client.wait_for("/joint_state", lambda m: m["cycle"] == max(logged), timeout=30)
    assert client.wait_for("/events", lambda m: m["kind"] == "disarmed", timeout=30)
    client.stop.set()
    client.join(5)
    received = [orjson.loads(data) for _, data in client.received["/joint_state"]]
    assert received == [logged[k] for k in sorted(logged)]        # every cycle, as logged, in order
    states = [orjson.loads(data) for _, data in client.received["/joint_states"]]
    assert len(states) == len(received) == len(client.received["/tf"])
    for message, state in zip(received, states):
        assert [j["name"] for j in state["joints"]] == ["joint1", "joint2"]
        assert [j["position"] for j in state["joints"]] == message["q"]
    assert len(client.received["/robot_description"]) == 3          # one per trial file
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
