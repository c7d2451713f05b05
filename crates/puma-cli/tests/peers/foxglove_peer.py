"""`puma serve --foxglove` seen by a client of Foxglove's WebSocket protocol that shares no code
with the server (the protocol foxglove.websocket.v1 defined, under the name the Foxglove SDK and
app negotiate today, `foxglove.sdk.v1`: the same operations, renamed): Python's `websockets`, rosbags' CDR for the ROS 2 channels, Google's
protobuf runtime on the schema the server advertises for `foxglove.Log`, Pinocchio for the URDF's
kinematics. Checks, against `puma/<arm>/state` heard on Zenoh:

* the advertised channels, encodings and schemas;
* `/robot_description` sent on subscription, equal to `puma export urdf`;
* `/joint_states` equal to the state of the same instant, log time = stamp;
* `/tf`'s chain base_link -> flange equal to Pinocchio's flange frame;
* `/puma/tracking`: the error is q_des - q and the torques the state's;
* `/puma/events`: the calibration's state changes as Log messages.

Prints one JSON line of figures; exits non-zero with the reason on the first failed check.
"""

import argparse
import base64
import json
import struct
import sys
import threading
import time

import numpy as np
import websockets
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from websockets.sync.client import connect

sys.path.insert(0, "clients/python")
from puma_client import PumaClient  # noqa: E402
from ros_checks import Checker, FlangeReference, open_client, stamp_ns  # noqa: E402

SUBPROTOCOL = "foxglove.sdk.v1"
EXPECTED = {
    "/robot_description": ("cdr", "std_msgs/msg/String", "ros2msg"),
    "/joint_states": ("cdr", "sensor_msgs/msg/JointState", "ros2msg"),
    "/tf": ("cdr", "tf2_msgs/msg/TFMessage", "ros2msg"),
    "/puma/tracking": ("json", "puma.Tracking", "jsonschema"),
    "/puma/events": ("protobuf", "foxglove.Log", "protobuf"),
}
MESSAGE_DATA = 0x01


CHECKER = Checker("foxglove peer")
fail, check = CHECKER.fail, CHECKER.check


def decoders(channels):
    """A decoder per channel id, each built from what the server advertised."""
    out = {}
    for c in channels:
        if c["schemaEncoding"] == "ros2msg":
            store = get_typestore(Stores.EMPTY)
            store.register(get_types_from_msg(c["schema"], c["schemaName"]))
            out[c["id"]] = (lambda store, name: lambda b: store.deserialize_cdr(b, name))(
                store, c["schemaName"])
        elif c["schemaEncoding"] == "jsonschema":
            json.loads(c["schema"])
            out[c["id"]] = lambda b: json.loads(b)
        elif c["schemaEncoding"] == "protobuf":
            files = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(c["schema"]))
            pool = descriptor_pool.DescriptorPool()
            for f in files.file:
                pool.Add(f)
            cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(c["schemaName"]))
            out[c["id"]] = (lambda cls: lambda b: cls.FromString(b))(cls)
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--ws", required=True, help="ws://host:port")
    parser.add_argument("--endpoint", required=True, help="the Zenoh endpoint of puma serve")
    parser.add_argument("--arm", default="puma560")
    parser.add_argument("--urdf", required=True)
    args = parser.parse_args()
    with open(args.urdf, encoding="utf-8") as f:
        urdf = f.read()

    session = open_client(args.endpoint)
    states = {}
    lock = threading.Lock()

    def on_state(sample):
        s = json.loads(sample.payload.to_string())
        with lock:
            states[s["published_unix_ns"]] = s

    state_sub = session.declare_subscriber(f"puma/{args.arm}/state", on_state)
    try:
        received, channels = listen(args)
    finally:
        state_sub.undeclare()
        session.close()
    check_received(args, urdf, states, received, channels)


def listen(args):
    """Connects, checks the advertisements, subscribes to every channel and collects 6 s of
    messages while the arm calibrates."""

    deadline = time.time() + 30.0
    while True:
        connected = False
        try:
            with connect(args.ws, subprotocols=[SUBPROTOCOL], open_timeout=5) as ws:
                connected = True
                return talk(ws, args)
        except (OSError, websockets.exceptions.InvalidHandshake) as e:
            if connected or isinstance(e, websockets.exceptions.InvalidStatus):
                raise
            check(time.time() < deadline, f"no Foxglove server at {args.ws} within 30 s: {e}")
            time.sleep(0.2)


def talk(ws, args):
    """The session on one connection."""
    check(ws.subprotocol == SUBPROTOCOL, f"subprotocol {ws.subprotocol}")
    channels = {}
    server_info = None
    while len(channels) < len(EXPECTED):
        text = ws.recv(timeout=10)
        check(isinstance(text, str), "a binary frame before the channels were advertised")
        op = json.loads(text)
        if op["op"] == "serverInfo":
            server_info = op
        elif op["op"] == "advertise":
            for c in op["channels"]:
                channels[c["topic"]] = c
    check(server_info is not None and server_info["name"] == "openpuma", f"serverInfo {server_info}")
    for topic, (encoding, schema_name, schema_encoding) in EXPECTED.items():
        c = channels.get(topic)
        check(c is not None, f"no channel {topic}: {list(channels)}")
        check((c["encoding"], c["schemaName"], c["schemaEncoding"])
              == (encoding, schema_name, schema_encoding), f"{topic}: {c}")
    decode = decoders(channels.values())
    by_sub = {}
    subscriptions = []
    for i, c in enumerate(channels.values(), start=1):
        subscriptions.append({"id": i, "channelId": c["id"]})
        by_sub[i] = c
    ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))

    calibration = threading.Thread(
        target=lambda: PumaClient(endpoint=args.endpoint, arm=args.arm).calibrate(), daemon=True)
    calibration.start()
    received = {topic: [] for topic in EXPECTED}
    until = time.time() + 6.0
    while time.time() < until:
        try:
            frame = ws.recv(timeout=1)
        except TimeoutError:
            continue
        if isinstance(frame, str):
            continue
        check(frame[0] == MESSAGE_DATA, f"opcode {frame[0]}")
        sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
        channel = by_sub[sub_id]
        received[channel["topic"]].append((log_time, decode[channel["id"]](frame[13:])))
    calibration.join(timeout=60)
    return received, channels


def check_received(args, urdf, states, received, channels):
    check(len(received["/robot_description"]) >= 1, "no /robot_description on subscription")
    check(received["/robot_description"][0][1].data == urdf, "the URDF differs from puma export urdf")

    matched = 0
    positions = {}
    for log_time, js in received["/joint_states"]:
        stamp = stamp_ns(js.header)
        check(stamp == log_time, "a joint state's log time is not its stamp")
        positions[stamp] = np.array(js.position)
        state = states.get(stamp)
        if state is not None:
            matched += 1
            check(list(js.position) == state["q_rad"] and list(js.effort) == state["tau_nm"],
                  f"a joint state differs from the state of its instant: {list(js.position)} "
                  f"{list(js.effort)} against {state['q_rad']} {state['tau_nm']}")
    check(matched >= 10, f"only {matched} joint states matched a state")

    reference = FlangeReference(urdf)
    worst_tf = 0.0
    for log_time, msg in received["/tf"]:
        q = positions.get(log_time)
        check(q is not None, "a /tf without its joint state")
        worst_tf = max(worst_tf, reference.chain_error(msg, q))
    check(worst_tf < 1e-9, f"/tf chain differs from Pinocchio's flange by {worst_tf}")

    tracked = 0
    by_t = {s["t_s"]: s for s in states.values()}
    for _, t in received["/puma/tracking"]:
        s = by_t.get(t["t_s"])
        if s is None:
            continue
        tracked += 1
        check(t["error_rad"] == [d - q for d, q in zip(s["q_des_rad"], s["q_rad"])],
              "a tracking error is not q_des - q")
        check(t["tau_nm"] == s["tau_nm"] and t["state"] == s["state"], "tracking figures differ")
    check(tracked >= 10, f"only {tracked} tracking messages matched a state")

    events = [e.message for _, e in received["/puma/events"]]
    check(any("calibrating" in m for m in events), f"no calibration event among {events}")
    print(json.dumps({
        "channels": len(channels), "joint_states": len(received["/joint_states"]),
        "joint_states_matched": matched, "tf": len(received["/tf"]), "tf_max_error": worst_tf,
        "tracking_matched": tracked, "events": events,
    }))


if __name__ == "__main__":
    main()
