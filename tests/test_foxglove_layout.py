"""deploy/foxglove/fdrio.json opens on our log: every topic, field and frame it names is in a demo log."""

from __future__ import annotations

import json
from pathlib import Path

from fdrio.mcaplog import RunLogReader, summarize
from fdrio.ros2.typesupport import TF_MESSAGE, deserialize
from fdrio.ros2.view import TF_STATIC_TOPIC, TF_TOPIC

LAYOUT = Path(__file__).resolve().parents[1] / "deploy" / "foxglove" / "fdrio.json"


def _panels(layout: dict, kind: str) -> list[dict]:
    return [config for panel_id, config in layout["configById"].items() if panel_id.split("!")[0] == kind]


def _panel_ids(node: object) -> set[str]:
    """The panel ids the layout tree places (a leaf is an id, a split has first and second)."""
    if isinstance(node, str):
        return {node}
    assert isinstance(node, dict)
    return _panel_ids(node["first"]) | _panel_ids(node["second"])


def _frames(mcap: Path) -> set[str]:
    frames = set()
    for message in RunLogReader(mcap).messages([TF_TOPIC, TF_STATIC_TOPIC]):
        for tr in deserialize(message.data, TF_MESSAGE).transforms:
            frames |= {tr.header.frame_id, tr.child_frame_id}
    return frames


def test_every_topic_field_and_frame_the_layout_names_is_in_a_demo_log(demo_run: dict[str, Path]) -> None:
    layout = json.loads(LAYOUT.read_text())
    assert _panel_ids(layout["layout"]) == set(layout["configById"])  # every configured panel is shown
    (three_d,), (image,), (plot,) = _panels(layout, "3D"), _panels(layout, "Image"), _panels(layout, "Plot")
    paths = [p["value"] for p in plot["paths"]]
    named = set(three_d["topics"]) | {image["imageMode"]["imageTopic"]} | {p.split(".", 1)[0] for p in paths}
    channels = summarize(demo_run["mcap"])["channels"]
    missing = sorted(named - set(channels))
    assert not missing, f"the layout names topics the log does not have: {missing}"
    assert channels[image["imageMode"]["imageTopic"]]["schema"] == "foxglove.CompressedImage"
    # the plotted fields are in the messages (the state channel is JSON)
    for path in paths:
        topic, field = path.split(".", 1)
        first = next(RunLogReader(demo_run["mcap"]).messages([topic]))
        assert isinstance(json.loads(first.data)[field], float), path
    # the followed frame and the frames the 3D panel lists are in the log's transform tree
    frames = _frames(demo_run["mcap"])
    assert three_d["followTf"] in frames
    assert {key.split(":", 1)[1] for key in three_d["transforms"]} <= frames
    assert three_d["layers"]["grid"]["frameId"] in frames
