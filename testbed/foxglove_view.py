"""Foxglove-native channels from our messages: export to MCAP, or serve live.

Foxglove cannot decode our msgpack channels, so this converts:

* ``/scene``  foxglove.SceneUpdate: the box, each robot and its plate (cubes)
  and the desired path (a line), from ``plant/truth``;
* ``/tf``     foxglove.FrameTransforms: world -> box, world -> robot_<id>;
* ``/status`` JSON (jsonschema) of the controller status: Plot panel paths
  such as ``/status.e_ct_m`` or ``/status.c[3]`` (d);
* ``/tracker/<body>`` JSON of the tracked poses, ``/robot/<id>/cmd`` JSON.

``export(log, out)`` writes a Foxglove MCAP; ``serve(...)`` runs the
foxglove-sdk WebSocket server and feeds it from a live Zenoh run or a replay.
"""

from __future__ import annotations

import io
import json
import math
from typing import Any

import foxglove
from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel
from foxglove.messages import (
    Color,
    CubePrimitive,
    FrameTransform,
    FrameTransforms,
    LinePrimitive,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    Timestamp,
    Vector3,
)

from testbed.codec import DecodeError, decode, json_schema, to_dict
from testbed.mcaplog import read_metadata, read_records
from testbed.messages import ControllerStatus, TrackedPose, TruthState, VelocityCommand
from testbed.scenario import Scenario, build_path, parse_scenario, scenario_from_metadata

BOX_COLOR = Color(r=0.8, g=0.6, b=0.3, a=0.9)
ROBOT_COLOR = Color(r=0.2, g=0.4, b=0.9, a=0.9)
PATH_COLOR = Color(r=0.1, g=0.1, b=0.1, a=1.0)


def _quat(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def _ts(ns: int) -> Timestamp:
    return Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)


class Converter:
    """Turns decoded messages into Foxglove channel logs within one context."""

    def __init__(self, sc: Scenario, context: Any) -> None:
        self.sc = sc
        self.scene = SceneUpdateChannel("/scene", context=context)
        self.tf = FrameTransformsChannel("/tf", context=context)
        self.context = context
        self._json: dict[str, Any] = {}
        path = build_path(sc.path)
        n = 100
        self.path_points = [Point3(x=x, y=y, z=0.0)
                            for x, y in (path.point_at(path.length_m * i / n) for i in range(n + 1))]

    def _json_channel(self, topic: str, cls: type) -> Any:
        ch = self._json.get(topic)
        if ch is None:
            ch = foxglove.Channel(topic, schema=json_schema(cls), message_encoding="json",
                                  context=self.context)
            self._json[topic] = ch
        return ch

    def on(self, topic: str, msg: Any, log_time_ns: int) -> None:
        if isinstance(msg, TruthState):
            self._truth(msg, log_time_ns)
        elif isinstance(msg, ControllerStatus):
            self._json_channel("/status", ControllerStatus).log(json.dumps(to_dict(msg)),
                                                                log_time=log_time_ns)
        elif isinstance(msg, TrackedPose):
            self._json_channel(f"/tracker/{msg.body}", TrackedPose).log(json.dumps(to_dict(msg)),
                                                                        log_time=log_time_ns)
        elif isinstance(msg, VelocityCommand):
            self._json_channel(f"/robot/{msg.robot_id}/cmd", VelocityCommand).log(
                json.dumps(to_dict(msg)), log_time=log_time_ns)

    def _truth(self, msg: TruthState, t: int) -> None:
        r, b = self.sc.robot, self.sc.box
        ents, tfs = [], []
        for body in msg.bodies:
            pose = Pose(position=Vector3(x=body.x_m, y=body.y_m, z=0.0), orientation=_quat(body.heading_rad))
            if body.name == "box":
                cubes = [CubePrimitive(pose=pose, size=Vector3(x=b.length_m, y=b.width_m, z=0.5),
                                       color=BOX_COLOR)]
            else:
                off = r.length_m / 2 + r.plate_gap_m + r.plate_depth_m / 2
                c, s = math.cos(body.heading_rad), math.sin(body.heading_rad)
                plate_pose = Pose(position=Vector3(x=body.x_m + c * off, y=body.y_m + s * off, z=0.0),
                                  orientation=_quat(body.heading_rad))
                cubes = [CubePrimitive(pose=pose, size=Vector3(x=r.length_m, y=r.width_m, z=0.28),
                                       color=ROBOT_COLOR),
                         CubePrimitive(pose=plate_pose, size=Vector3(x=r.plate_depth_m, y=r.plate_width_m, z=0.3),
                                       color=Color(r=0.9, g=0.2, b=0.2, a=0.9))]
            ents.append(SceneEntity(timestamp=_ts(msg.stamp_ns), frame_id="world", id=body.name, cubes=cubes))
            tfs.append(FrameTransform(timestamp=_ts(msg.stamp_ns), parent_frame_id="world",
                                      child_frame_id=body.name,
                                      translation=Vector3(x=body.x_m, y=body.y_m, z=0.0),
                                      rotation=_quat(body.heading_rad)))
        ents.append(SceneEntity(timestamp=_ts(msg.stamp_ns), frame_id="world", id="path",
                                lines=[LinePrimitive(thickness=0.03, points=self.path_points,
                                                     color=PATH_COLOR)]))
        self.scene.log(SceneUpdate(entities=ents), log_time=t)
        self.tf.log(FrameTransforms(transforms=tfs), log_time=t)


def scenario_from_log(data: bytes) -> Scenario:
    return scenario_from_metadata(read_metadata(io.BytesIO(data)))


def export(log_path: str, out_path: str) -> int:
    """Write a Foxglove-readable MCAP of a log; returns messages converted."""
    with open(log_path, "rb") as f:
        data = f.read()
    ctx = foxglove.Context()
    writer = foxglove.open_mcap(out_path, allow_overwrite=True, context=ctx)
    conv = Converter(scenario_from_log(data), ctx)
    n = 0
    for rec in read_records(io.BytesIO(data)):
        try:
            msg = decode(rec.data)
        except DecodeError:
            continue
        conv.on(rec.topic, msg, rec.log_time_ns)
        n += 1
    writer.close()
    return n


def serve(session: Any, run_id: str, port: int, stop: Any, host: str = "127.0.0.1") -> None:
    """Foxglove WebSocket server fed live from Zenoh (a running system or a replay)."""
    import queue
    import time

    from testbed import keys

    ctx = foxglove.Context()
    server = foxglove.start_server(name=f"testbed {run_id}", host=host, port=port, context=ctx)
    q: queue.SimpleQueue[tuple[int, str, bytes]] = queue.SimpleQueue()
    sub = session.declare_subscriber(
        keys.everything(run_id), lambda s: q.put((time.time_ns(), str(s.key_expr), s.payload.to_bytes())))
    conv: Converter | None = None
    try:
        while not stop.is_set():
            try:
                t, key, payload = q.get(timeout=0.1)
            except queue.Empty:
                continue
            try:
                msg = decode(payload)
            except DecodeError:
                continue
            if conv is None:
                conv = Converter(_live_scenario(), ctx)
            conv.on(key, msg, t)
    finally:
        sub.undeclare()
        server.stop()


def _live_scenario() -> Scenario:
    # geometry for drawing only: the shipped paper scenario's sizes
    from testbed.scenario import load_scenario

    try:
        return load_scenario("deploy/scenarios/paper.toml")
    except Exception:
        return parse_scenario("")
