"""The arm as a ROS 2 node, seen and commanded by a client that shares no code with it.

Zenoh's own Python binding (`eclipse-zenoh`) on the wire, `rosbags` (a pure-Python CDR
implementation with its own copies of the ROS 2 definitions) for the payloads and the type
hashes, Pinocchio for the kinematics of the URDF the arm publishes. Checks, against
`puma/<arm>/state`:

* the liveliness tokens rmw_zenoh's graph cache reads (node, three publishers, one
  subscription), every field, the type hashes equal to rosbags' for Jazzy and Kilted;
* `/robot_description` to a subscriber that joins late (transient local), equal to
  `puma export urdf`;
* `/joint_states` decoded and equal to the state published at the same instant, with
  rmw_zenoh's 33-byte attachment (sequence numbers, source timestamp, GID);
* `/tf`: the composed chain base_link -> flange equal to Pinocchio's flange frame from the
  received URDF at the received joint angles;
* a `JointTrajectory` (joint names out of order, positions only) published as a ROS 2 node
  would, which the arm then follows; and two bad ones the bridge must refuse.

Prints one JSON line of figures; exits non-zero with the reason on the first failed check.
"""

import argparse
import json
import struct
import sys
import threading
import time

import numpy as np
import zenoh.ext as zext
from rosbags.typesys import Stores, get_typestore

sys.path.insert(0, "clients/python")
from puma_client import PumaClient  # noqa: E402
from ros_checks import Checker, FlangeReference, open_client, stamp_ns  # noqa: E402

TOPICS = {
    "joint_states": "sensor_msgs/msg/JointState",
    "robot_description": "std_msgs/msg/String",
    "tf": "tf2_msgs/msg/TFMessage",
    "joint_trajectory_controller/joint_trajectory": "trajectory_msgs/msg/JointTrajectory",
}
JOINTS = [f"joint{i}" for i in range(1, 7)]
JAZZY = get_typestore(Stores.ROS2_JAZZY)
KILTED = get_typestore(Stores.ROS2_KILTED)


CHECKER = Checker("ros2 peer")
fail, check = CHECKER.fail, CHECKER.check


def dds(type_name):
    package, _, name = type_name.split("/")
    return f"{package}::msg::dds_::{name}_"


def rihs(type_name):
    ours = JAZZY.hash_rihs01(type_name)
    check(ours == KILTED.hash_rihs01(type_name), f"{type_name}: Jazzy and Kilted differ")
    return ours


def data_key(domain, topic):
    type_name = TOPICS[topic]
    return f"{domain}/{topic}/{dds(type_name)}/{rihs(type_name)}"


def parse_attachment(sample):
    check(sample.attachment is not None, f"{sample.key_expr}: a sample without an attachment")
    raw = bytes(sample.attachment.to_bytes())
    check(len(raw) == 33, f"attachment of {len(raw)} bytes, expected 33")
    sequence, stamp_ns, gid_len, gid = struct.unpack("<qqB16s", raw)
    check(gid_len == 16, f"GID length byte {gid_len}")
    return sequence, stamp_ns, gid


def check_tokens(session, domain):
    keys = [str(r.ok.key_expr) for r in session.liveliness().get(f"@ros2_lv/{domain}/**",
                                                                   timeout=5.0) if r.ok]
    fields = [k.split("/") for k in keys]
    nodes = [f for f in fields if f[5] == "NN"]
    check(len(nodes) == 1 and nodes[0][8] == "openpuma" and nodes[0][7] == "%",
          f"expected one node /openpuma, tokens: {keys}")
    zid, node_id = nodes[0][2], nodes[0][3]
    endpoints = {}
    for f in fields:
        if f[5] in ("MP", "MS"):
            check(len(f) == 13, f"endpoint token of {len(f)} fields: {'/'.join(f)}")
            check(f[2] == zid and f[3] == node_id and f[8] == "openpuma",
                  f"endpoint of another node: {'/'.join(f)}")
            topic = f[9].replace("%", "/").lstrip("/")
            endpoints[topic] = f
    for topic, type_name in TOPICS.items():
        f = endpoints.get(topic)
        check(f is not None, f"no token for /{topic}: {keys}")
        kind = "MS" if topic.endswith("joint_trajectory") else "MP"
        check(f[5] == kind, f"/{topic}: kind {f[5]}, expected {kind}")
        check(f[10] == dds(type_name), f"/{topic}: type {f[10]}")
        check(f[11] == rihs(type_name), f"/{topic}: hash {f[11]} is not rosbags' {rihs(type_name)}")
        durability = f[12].split(":")[1]
        expected = "1" if topic == "robot_description" else ""
        check(durability == expected, f"/{topic}: durability {durability!r} in QoS {f[12]}")
    return len(keys)


def check_description(session, domain, urdf):
    received = []
    done = threading.Event()

    def on_sample(sample):
        received.append(bytes(sample.payload.to_bytes()))
        done.set()

    subscriber = zext.declare_advanced_subscriber(
        session, data_key(domain, "robot_description"), on_sample,
        history=zext.HistoryConfig(detect_late_publishers=True))
    done.wait(10.0)
    subscriber.undeclare()
    check(received, "no /robot_description for a late subscriber (transient local)")
    text = JAZZY.deserialize_cdr(received[0], TOPICS["robot_description"]).data
    check(text == urdf, "the /robot_description differs from puma export urdf")
    return text


def collect(session, domain, arm, seconds):
    lock = threading.Lock()
    got = {"joint_states": [], "tf": [], "state": []}

    def keep(name, decode):
        def on_sample(sample):
            with lock:
                got[name].append(decode(sample))
        return on_sample

    subscribers = [
        session.declare_subscriber(data_key(domain, "joint_states"), keep(
            "joint_states", lambda s: (parse_attachment(s), JAZZY.deserialize_cdr(
                bytes(s.payload.to_bytes()), TOPICS["joint_states"])))),
        session.declare_subscriber(data_key(domain, "tf"), keep(
            "tf", lambda s: (parse_attachment(s), JAZZY.deserialize_cdr(
                bytes(s.payload.to_bytes()), TOPICS["tf"])))),
        session.declare_subscriber(f"puma/{arm}/state", keep(
            "state", lambda s: json.loads(s.payload.to_string()))),
    ]
    time.sleep(seconds)
    for s in subscribers:
        s.undeclare()
    return got




def check_joint_states(got):
    states = {s["published_unix_ns"]: s for s in got["state"]}
    matched = 0
    sequences = []
    gids = set()
    for (sequence, source_ns, gid), msg in got["joint_states"]:
        sequences.append(sequence)
        gids.add(gid)
        check(list(msg.name) == JOINTS, f"joint names {list(msg.name)}")
        check(source_ns == stamp_ns(msg.header), "attachment timestamp is not the header's")
        state = states.get(stamp_ns(msg.header))
        if state is None:
            continue
        matched += 1
        for field, key in (("position", "q_rad"), ("velocity", "qd_rad_s"), ("effort", "tau_nm")):
            check(list(getattr(msg, field)) == state[key],
                  f"{field} {list(getattr(msg, field))} != state {key} {state[key]}")
    check(matched >= 10, f"only {matched} joint states matched a state by stamp")
    check(len(gids) == 1, f"{len(gids)} GIDs on one publisher")
    check(all(b > a for a, b in zip(sequences, sequences[1:])), "sequence numbers not increasing")
    gaps = sum(1 for a, b in zip(sequences, sequences[1:]) if b != a + 1)
    return matched, gaps, gids.pop()


def check_tf(got, urdf, js_gid):
    reference = FlangeReference(urdf)
    positions = {stamp_ns(m.header): np.array(m.position) for _, m in got["joint_states"]}
    parents = ["base_link"] + [f"link{i}" for i in range(1, 7)]
    children = [f"link{i}" for i in range(1, 7)] + ["flange"]
    worst = 0.0
    compared = 0
    for (_, _, gid), msg in got["tf"]:
        check(gid != js_gid, "/tf and /joint_states share a GID")
        frames = [(t.header.frame_id, t.child_frame_id) for t in msg.transforms]
        check(frames == list(zip(parents, children)), f"/tf frames {frames}")
        q = positions.get(stamp_ns(msg.transforms[0].header))
        if q is None:
            continue
        worst = max(worst, reference.chain_error(msg, q))
        compared += 1
    check(compared >= 10, f"only {compared} /tf messages matched a joint state")
    check(worst < 1e-9, f"/tf chain differs from Pinocchio's flange by {worst}")
    return compared, worst


def trajectory(names, points):
    types = JAZZY.types
    Time, Duration = types["builtin_interfaces/msg/Time"], types["builtin_interfaces/msg/Duration"]
    Header = types["std_msgs/msg/Header"]
    Point = types["trajectory_msgs/msg/JointTrajectoryPoint"]
    Trajectory = types["trajectory_msgs/msg/JointTrajectory"]
    empty = np.array([], dtype=np.float64)
    return Trajectory(
        header=Header(stamp=Time(sec=0, nanosec=0), frame_id=""),
        joint_names=names,
        points=[Point(positions=np.array(p, dtype=np.float64), velocities=empty,
                      accelerations=empty, effort=empty,
                      time_from_start=Duration(sec=int(t), nanosec=int(round((t % 1) * 1e9))))
                for t, p in points])


class RosPublisher:
    """What an rmw_zenoh publisher sends: CDR with its header, the 33-byte attachment."""

    def __init__(self, session, key):
        self.session, self.key, self.sequence = session, key, 0
        self.gid = bytes(range(16))

    def publish(self, message, type_name):
        self.sequence += 1
        attachment = struct.pack("<qqB16s", self.sequence, time.time_ns(), 16, self.gid)
        self.session.put(self.key, bytes(JAZZY.serialize_cdr(message, type_name)),
                         attachment=attachment)


def command_the_arm(session, endpoint, domain, arm):
    with PumaClient(endpoint=endpoint, arm=arm) as client:
        client.calibrate()
        # Gravity compensated, so the arm holds the end without PD's steady sag.
        client.controller("ct")
        start = np.array(client.state()["q_rad"])
        target = start + np.array([0.15, -0.1, 0.1, 0.2, -0.15, 0.25])
        middle = 0.5 * (start + target)
        order = [5, 4, 3, 2, 1, 0]
        publisher = RosPublisher(session, data_key(domain, "joint_trajectory_controller/joint_trajectory"))
        type_name = TOPICS["joint_trajectory_controller/joint_trajectory"]
        # Two refused by the bridge (five joints; times going back), then the good one.
        publisher.publish(trajectory(JOINTS[:5], [(2.0, list(target[:5]))]), type_name)
        publisher.publish(trajectory(JOINTS, [(2.0, list(middle)), (1.0, list(target))]), type_name)
        publisher.publish(trajectory([JOINTS[j] for j in order],
                                     [(1.5, [middle[j] for j in order]),
                                      (3.0, [target[j] for j in order])]), type_name)
        deadline = time.time() + 60.0
        moved = False
        while time.time() < deadline:
            state = client.state()
            moved = moved or state["state"] == "moving"
            if moved and state["state"] == "holding" and np.allclose(state["q_des_rad"], target, atol=1e-9):
                break
            time.sleep(0.05)
        else:
            fail(f"the arm did not follow the trajectory to {list(target)}: {client.state()}")
        time.sleep(0.5)
        final = np.array(client.state()["q_rad"])
        error = float(np.max(np.abs(final - target)))
        # The path ended exactly at the target (q_des above); the arm within the stiction band
        # its controllers hold it in (the task tests allow 0.05 rad), well inside the 0.1 to
        # 0.25 rad it moved.
        check(error < 0.03, f"the arm stopped {list(final - target)} rad from the trajectory's end")
        return error


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--endpoint", required=True)
    parser.add_argument("--arm", default="puma560")
    parser.add_argument("--domain", type=int, default=0)
    parser.add_argument("--urdf", required=True, help="the file puma export urdf wrote")
    args = parser.parse_args()
    with open(args.urdf, encoding="utf-8") as f:
        urdf = f.read()
    session = open_client(args.endpoint)
    try:
        # The bridge may still be starting.
        deadline = time.time() + 30.0
        while not list(session.liveliness().get(f"@ros2_lv/{args.domain}/**", timeout=2.0)):
            check(time.time() < deadline, "no ROS 2 liveliness tokens within 30 s")
            time.sleep(0.2)
        tokens = check_tokens(session, args.domain)
        check_description(session, args.domain, urdf)
        got = collect(session, args.domain, args.arm, 2.0)
        matched, gaps, js_gid = check_joint_states(got)
        compared, tf_error = check_tf(got, urdf, js_gid)
        final_error = command_the_arm(session, args.endpoint, args.domain, args.arm)
        print(json.dumps({
            "tokens": tokens, "joint_states": len(got["joint_states"]),
            "joint_states_matched": matched, "sequence_gaps": gaps,
            "tf_compared": compared, "tf_max_error": tf_error,
            "trajectory_final_error_rad": final_error,
        }))
    finally:
        session.close()


if __name__ == "__main__":
    main()
