"""Foxglove: the export carries native channels; the live server speaks the protocol."""

import asyncio
import json
import struct
import threading
import time

import websockets
from mcap.reader import make_reader

from testbed import keys
from testbed.codec import encode
from testbed.foxglove_view import export, serve
from testbed.launch import free_port, run_sim_trial
from testbed.messages import BodyState, ControllerStatus, TruthState
from testbed.scenario import for_trial, load_scenario
from testbed.transport.zenoh import ZenohArgs, open_session


def test_export_has_foxglove_schemas_and_json_status(tmp_path):
    sc, pose = for_trial(load_scenario("deploy/scenarios/paper.toml", ["run.duration_s=3.0"]), 0)
    log = tmp_path / "t.mcap"
    run_sim_trial(sc, pose, log)
    out = tmp_path / "fox.mcap"
    export(str(log), str(out))
    with open(out, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        schemas = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        encodings = {c.topic: c.message_encoding for c in summary.channels.values()}
        assert schemas["/scene"] == "foxglove.SceneUpdate"
        assert schemas["/tf"] == "foxglove.FrameTransforms"
        assert encodings["/status"] == "json"
        statuses = [json.loads(m.data) for _, ch, m in reader.iter_messages(topics=["/status"])]
    assert len(statuses) == 30 and "e_ct_m" in statuses[-1] and len(statuses[-1]["c"]) == 6


def test_live_websocket_protocol(tmp_path):
    ep = f"tcp/127.0.0.1:{free_port()}"
    port = free_port()
    stop = threading.Event()
    with open_session(ZenohArgs(mode="peer", listen=(ep,))) as s_view, \
            open_session(ZenohArgs(mode="peer", connect=(ep,))) as s_pub:
        th = threading.Thread(target=serve, args=(s_view, "live", port, stop))
        th.start()
        time.sleep(0.5)

        def publish_some(n):
            for i in range(n):
                t = time.time_ns()
                s_pub.put(keys.truth("live"), encode(TruthState(t, i, (
                    BodyState("box", 1.0, 0.0, 0.0, 0, 0, 0), BodyState("robot_1", 0, 0.5, 0, 0, 0, 0)))))
                st = ControllerStatus(t, i, 0.1 * i, 0.0, 0.0, 0.0, False, *([(0.0,) * 6] * 7),
                                      (0.0, 0.0, 0.0), False, "", ())
                s_pub.put(keys.status("live"), encode(st))
                time.sleep(0.02)

        publish_some(5)  # channels appear when first logged

        async def client():
            async with websockets.connect(f"ws://127.0.0.1:{port}",
                                          subprotocols=["foxglove.sdk.v1"]) as ws:
                channels = {}
                info = None
                deadline = time.monotonic() + 5
                while time.monotonic() < deadline and not {"/status", "/scene"} <= set(channels):
                    m = json.loads(await asyncio.wait_for(ws.recv(), 5))
                    if m["op"] == "serverInfo":
                        info = m
                    elif m["op"] == "advertise":
                        channels.update({c["topic"]: c for c in m["channels"]})
                assert info is not None
                await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                    {"id": 7, "channelId": channels["/status"]["id"]}]}))
                feeder = threading.Thread(target=publish_some, args=(20,))
                feeder.start()
                while True:
                    frame = await asyncio.wait_for(ws.recv(), 5)
                    if isinstance(frame, bytes) and frame[0] == 0x01:
                        sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
                        payload = json.loads(frame[13:])
                        feeder.join()
                        return channels, sub_id, payload

        try:
            channels, sub_id, payload = asyncio.run(client())
        finally:  # never leave the server thread running on a failure
            stop.set()
            th.join(10)
    assert channels["/scene"]["schemaName"] == "foxglove.SceneUpdate"
    assert channels["/status"]["encoding"] == "json"
    assert sub_id == 7 and "e_ct_m" in payload
