"""The Foxglove layout shipped as foxglove_layout.json, built with foxglove-sdk's layout types
(the format Foxglove itself defines, not a hand-kept JSON): the arm in 3D from its URDF and
joint states, the joints' positions against the reference, their errors, the torque and its
learned part, the learning memories, the events.

Regenerate after a change here: `python -m scara_hil.viz.layout` (a test checks the file is current).
"""
from __future__ import annotations

import json
from pathlib import Path

import foxglove.layouts as fl

LAYOUT_FILE = Path(__file__).with_name("foxglove_layout.json")
# what its panels subscribe to (Foxglove subscribes only to the topics its panels show)
TOPICS = ("/robot_description", "/joint_states", "/events", "/joint_state", "/reference", "/error", "/torque",
          "/learning")


def layout() -> fl.Layout:
    def plot(title: str, *series: tuple[str, str]) -> fl.PlotPanel:
        return fl.PlotPanel(title=title, config=fl.PlotConfig(
            paths=[fl.PlotSeries(value=path, label=label) for path, label in series], show_legend=True))

    def joints(topic: str, field: str, name: str) -> list[tuple[str, str]]:
        return [(f"{topic}.{field}[{j}]", f"{name} joint {j + 1}") for j in range(2)]

    arm = fl.ThreeDeePanel(title="arm", config=fl.ThreeDeeConfig(follow_tf="base_link", layers={
        "grid": fl.BaseRendererGridLayerSettings(),
        "urdf": fl.BaseRendererUrdfLayerSettings(label="SCARA", source_type="topic", topic="/robot_description",
                                                 control_mode="jointStates", joint_states_topic="/joint_states")}))
    left = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(proportion=2, content=arm),
        fl.SplitItem(content=fl.LogPanel(title="events", config=fl.LogConfig(topic_to_render="/events")))])
    right = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=plot("joint position (rad)", *joints("/joint_state", "q", "q"),
                                  *joints("/reference", "q_d", "q_d"))),
        fl.SplitItem(content=plot("joint error (rad)", *joints("/error", "e", "e"))),
        fl.SplitItem(content=plot("torque (N·m)", *joints("/torque", "command", "τ"), *joints("/torque", "tau_o", "τ_o"))),
        fl.SplitItem(content=plot("learning memories", *joints("/learning", "tau_o_memory", "τ_o memory"),
                                  ("/learning.d0_hat", "d̂0"))),
    ])
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[fl.SplitItem(content=left),
                                                                        fl.SplitItem(content=right)]))


def layout_json() -> str:
    return json.dumps(json.loads(layout().to_json()), indent=1, ensure_ascii=False) + "\n"


if __name__ == "__main__":
    LAYOUT_FILE.write_text(layout_json())
    print(LAYOUT_FILE)
