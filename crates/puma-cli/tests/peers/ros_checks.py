"""What the ROS 2, Foxglove and MCAP peers check alike: failing with a reason, stamps, a `/tf`
chain against Pinocchio's flange frame of the URDF; and their Zenoh session."""

import json
import sys

import numpy as np
import pinocchio as pin
import zenoh


class Checker:
    """`check(condition, message)`: exits non-zero naming the peer and the reason."""

    def __init__(self, peer):
        self.peer = peer

    def fail(self, message):
        print(f"{self.peer}: {message}", file=sys.stderr)
        sys.exit(1)

    def check(self, condition, message):
        if not condition:
            self.fail(message)


def stamp_ns(header):
    """A ROS header's stamp in ns since the epoch."""
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


class FlangeReference:
    """Pinocchio's flange frame of a URDF, and the largest difference a `/tf` chain has from it."""

    def __init__(self, urdf):
        self.model = pin.buildModelFromXML(urdf)
        self.data = self.model.createData()
        self.flange = self.model.getFrameId("flange")

    def chain_error(self, tf_message, q):
        """The composed base_link -> flange chain of `tf_message` against the flange at `q`
        (the URDF's joint order), largest entry of the difference of the 4x4 matrices."""
        pose = pin.SE3.Identity()
        for t in tf_message.transforms:
            r, v = t.transform.rotation, t.transform.translation
            quat = pin.Quaternion(r.w, r.x, r.y, r.z)
            if abs(quat.norm() - 1.0) > 1e-12:
                return float("inf")
            pose = pose * pin.SE3(quat.matrix(), np.array([v.x, v.y, v.z]))
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return float(np.max(np.abs(pose.homogeneous - self.data.oMf[self.flange].homogeneous)))


def open_client(endpoint):
    """A Zenoh client session to `endpoint` (scouting off), as `puma_client.PumaClient` opens
    one."""
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(conf)
