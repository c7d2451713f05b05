"""A servo log's ROS 2 topics read by tools that share no code with the writer.

The MCAP file is read by Foxglove's `mcap` reader; every schema in it is parsed by `rosbags`
(from the file's own `ros2msg` text) and every message decoded by rosbags' CDR, also with
rosbags' own Jazzy definitions. Checks: `/robot_description` once at the file's start, equal to
`puma export urdf`; `/joint_states` at 100 Hz, each equal to the tick record of its log time;
`/tf`'s chain base_link -> flange equal to Pinocchio's flange frame from the URDF at the joint
state's angles; stamps equal to the log times. Prints one JSON line of figures.
"""

import argparse
import json
import sys

import numpy as np
from mcap.reader import make_reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from ros_checks import Checker, FlangeReference, stamp_ns  # noqa: E402

JAZZY = get_typestore(Stores.ROS2_JAZZY)


CHECKER = Checker("mcap ros2 peer")
fail, check = CHECKER.fail, CHECKER.check




def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--mcap", required=True)
    parser.add_argument("--urdf", required=True)
    args = parser.parse_args()
    with open(args.urdf, encoding="utf-8") as f:
        urdf = f.read()
    messages = {}
    with open(args.mcap, "rb") as f:
        reader = make_reader(f)
        stores = {}
        for schema, channel, message in reader.iter_messages():
            check(schema.encoding == "ros2msg" and channel.message_encoding == "cdr",
                  f"{channel.topic}: {schema.encoding}/{channel.message_encoding}")
            if schema.name not in stores:
                store = get_typestore(Stores.EMPTY)
                store.register(get_types_from_msg(schema.data.decode(), schema.name))
                stores[schema.name] = store
            decoded = stores[schema.name].deserialize_cdr(message.data, schema.name)
            if channel.topic != "/puma/servo/tick":
                # The same bytes with rosbags' own copy of the definition.
                again = JAZZY.deserialize_cdr(message.data, schema.name)
                check(type(again).__name__ == type(decoded).__name__, schema.name)
            messages.setdefault(channel.topic, []).append((message.log_time, decoded))
    ticks = {t: m for t, m in messages["/puma/servo/tick"]}
    descriptions = messages.get("/robot_description", [])
    check(len(descriptions) == 1, f"{len(descriptions)} robot descriptions in one file")
    check(descriptions[0][0] == min(ticks), "the description is not at the file's start")
    check(descriptions[0][1].data == urdf, "the logged URDF differs from puma export urdf")

    joint_states = messages["/joint_states"]
    span_s = (max(ticks) - min(ticks)) * 1e-9
    expected = span_s * 100.0
    check(abs(len(joint_states) - expected) <= 2, f"{len(joint_states)} joint states in {span_s} s")
    worst_q = 0.0
    positions = {}
    for log_time, js in joint_states:
        check(stamp_ns(js.header) == log_time, "a joint state's stamp is not its log time")
        check(list(js.name) == [f"joint{i}" for i in range(1, 7)], f"names {list(js.name)}")
        tick = ticks.get(log_time)
        check(tick is not None, f"no tick record at {log_time}")
        # The tick log stores float32; the joint state float64.
        worst_q = max(worst_q, float(np.max(np.abs(np.array(js.position) - np.array(tick.q)))))
        check(np.allclose(js.effort, tick.tau, rtol=1e-6, atol=1e-4), "efforts differ from tau")
        positions[log_time] = np.array(js.position)
    check(worst_q < 1e-5, f"joint states differ from the ticks' q by {worst_q}")

    reference = FlangeReference(urdf)
    worst_tf = 0.0
    tfs = messages["/tf"]
    check(len(tfs) == len(joint_states), f"{len(tfs)} /tf for {len(joint_states)} joint states")
    for log_time, msg in tfs:
        check(all(stamp_ns(t.header) == log_time for t in msg.transforms), "a /tf stamp")
        worst_tf = max(worst_tf, reference.chain_error(msg, positions[log_time]))
    check(worst_tf < 1e-9, f"/tf chain differs from Pinocchio's flange by {worst_tf}")
    print(json.dumps({
        "ticks": len(ticks), "joint_states": len(joint_states), "tf": len(tfs),
        "span_s": span_s, "max_q_difference_rad": worst_q, "tf_max_error": worst_tf,
    }))


if __name__ == "__main__":
    main()
