"""The Foxglove layout shipped for the live view (layout.json beside this file).

Built with the SDK's own layout model (`foxglove.layouts`), so the file is in the format
Foxglove defines. Regenerate after changing a panel:

    python -m hilbench.live.layout > src/hilbench/live/layout.json

Panels: a 3D view following the chair (scene, trail, sonar ranges), plots of v and w
(demand, DUT command, applied command, actual) and of the assist flags, the events log
(faults, DUT events, verdicts), and raw messages (the decoded MOTOR_COMMAND frame by
default; any topic can be picked in the panel).
"""

from __future__ import annotations

import sys

import foxglove.layouts as fl

from hilbench import bus as keys
from hilbench.live import topics as tp
from hilbench.live.scene import CHAIR_FRAME, WORLD_FRAME

MOTOR = tp.bus_topic(keys.CAN_FRAME.format(name="MOTOR_COMMAND"))
DEMAND = tp.bus_topic(keys.DRIVER_DEMAND)
PLANT_CMD = tp.bus_topic(keys.PLANT_CMD)
STATE = tp.bus_topic(keys.PLANT_STATE)
CONTACT = tp.bus_topic(keys.WORLD_CONTACT)


def _series(path: str, label: str) -> fl.PlotSeries:
    return fl.PlotSeries(value=path, label=label, enabled=True)


def _plot(title: str, series: list[fl.PlotSeries]) -> fl.PlotPanel:
    return fl.PlotPanel(title=title, config=fl.PlotConfig(paths=series, show_legend=True,
                                                          time_window_mode="sliding",
                                                          following_view_width=20.0))


def build_layout() -> fl.Layout:
    """The live view's layout."""
    scene_3d = fl.ThreeDeePanel(title="chair, obstacles and sonar", config=fl.ThreeDeeConfig(
        follow_tf=CHAIR_FRAME, fixed_frame=WORLD_FRAME, follow_mode="follow-position",
        camera_state=fl.ThreeDeeCameraState(distance=8.0, perspective=False, phi=0.0),
        topics={
            tp.SCENE: fl.BaseRendererSceneUpdateTopicSettings(visible=True),
            tp.TRAIL: fl.BaseRendererPosesTopicSettings(visible=True, type="line",
                                                        line_width=0.05),
            tp.SONAR: fl.BaseRendererLaserScanTopicSettings(visible=True),
        }))
    v_plot = _plot("v (m/s): demand, DUT command, applied, actual", [
        _series(f"{DEMAND}.v_d", "demand v_d"),
        _series(f"{MOTOR}.signals.v_cmd", "DUT command v_cmd"),
        _series(f"{PLANT_CMD}.v_cmd", "applied v_cmd"),
        _series(f"{STATE}.v", "actual v")])
    w_plot = _plot("w (rad/s): demand, DUT command, applied, actual", [
        _series(f"{DEMAND}.w_d", "demand w_d"),
        _series(f"{MOTOR}.signals.w_cmd", "DUT command w_cmd"),
        _series(f"{PLANT_CMD}.w_cmd", "applied w_cmd"),
        _series(f"{STATE}.w", "actual w")])
    assist_plot = _plot("assist flags and clearance (m)", [
        _series(f"{MOTOR}.signals.longitudinal_assist", "longitudinal assist"),
        _series(f"{MOTOR}.signals.lateral_assist", "lateral assist"),
        _series(f"{MOTOR}.signals.safe_stop", "safe stop"),
        _series(f"{CONTACT}.clearance", "clearance")])
    events = fl.LogPanel(title="events: faults, DUT, verdicts",
                         config=fl.LogConfig(topic_to_render=tp.EVENTS))
    raw = fl.RawMessagesPanel(title="raw messages",
                              config=fl.RawMessagesConfig(topic_path=MOTOR))
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=scene_3d),
        fl.SplitItem(proportion=2, content=fl.SplitContainer(direction="column", items=[
            fl.SplitItem(content=v_plot), fl.SplitItem(content=w_plot),
            fl.SplitItem(content=assist_plot)])),
        fl.SplitItem(proportion=2, content=fl.SplitContainer(direction="column", items=[
            fl.SplitItem(content=events), fl.SplitItem(content=raw)])),
    ]))


def layout_json() -> str:
    """The layout as the shipped file holds it (indented, newline-terminated)."""
    import json

    return json.dumps(json.loads(build_layout().to_json()), indent=2) + "\n"


if __name__ == "__main__":
    sys.stdout.write(layout_json())
