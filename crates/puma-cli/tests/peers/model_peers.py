"""The exported model through the peers' own loaders: Pinocchio (PyPI `pin`) for URDF, MuJoCo
(PyPI `mujoco`) for MJCF. Reads JSON lines `{"q", "qd", "qdd"}` on stdin and prints one JSON line
per state with what the peer computes; the first line printed describes the loaded model.

    python3 model_peers.py pinocchio FILE.urdf < states.jsonl
    python3 model_peers.py mujoco FILE.xml < states.jsonl

Pinocchio: the flange frame's pose, its Jacobian in world-aligned axes at its origin (rows
vx vy vz wx wy wz), RNEA, CRBA (symmetrised: Pinocchio fills the upper triangle). MuJoCo: the
`flange` site's pose, mj_inverse with the joints' damping and friction loss set to zero and
contacts off (the rigid bodies and the armature alone), mj_fullM.
"""

import json
import sys

import numpy as np


def pinocchio_peer(path):
    import pinocchio as pin

    model = pin.buildModelFromUrdf(path)
    data = model.createData()
    flange = model.getFrameId("flange")
    names = [model.names[i] for i in range(1, model.njoints)]
    print(json.dumps({
        "loader": "pinocchio " + pin.__version__,
        "joints": names,
        "nq": model.nq,
        "velocity_limit": list(model.velocityLimit),
        "effort_limit": list(model.effortLimit),
        "lower": list(model.lowerPositionLimit),
        "upper": list(model.upperPositionLimit),
        "damping": list(model.damping),
        "friction": list(model.friction),
        "gravity": list(model.gravity.linear),
    }), flush=True)
    for line in sys.stdin:
        s = json.loads(line)
        q, qd, qdd = (np.array(s[k], dtype=float) for k in ("q", "qd", "qdd"))
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        pose = data.oMf[flange].homogeneous
        jac = pin.computeFrameJacobian(model, data, q, flange, pin.LOCAL_WORLD_ALIGNED)
        tau = pin.rnea(model, data, q, qd, qdd)
        m = pin.crba(model, data, q)
        m = np.triu(m) + np.triu(m, 1).T
        print(json.dumps({"T": pose.tolist(), "J": jac.tolist(), "tau": tau.tolist(),
                          "M": m.tolist()}), flush=True)


def mujoco_peer(path):
    import mujoco

    model = mujoco.MjModel.from_xml_path(path)
    data = mujoco.MjData(model)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "flange")
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(model.njnt)]
    print(json.dumps({
        "loader": "mujoco " + mujoco.__version__,
        "joints": names,
        "nq": int(model.nq),
        "armature": model.dof_armature.tolist(),
        "damping": model.dof_damping.tolist(),
        "frictionloss": model.dof_frictionloss.tolist(),
        "range": model.jnt_range.tolist(),
        "ctrlrange": model.actuator_ctrlrange.tolist(),
        "gravity": model.opt.gravity.tolist(),
        "site": int(site),
    }), flush=True)
    model.dof_damping[:] = 0.0
    model.dof_frictionloss[:] = 0.0
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    full = np.zeros((model.nv, model.nv))
    for line in sys.stdin:
        s = json.loads(line)
        data.qpos[:] = s["q"]
        data.qvel[:] = s["qd"]
        data.qacc[:] = s["qdd"]
        mujoco.mj_inverse(model, data)
        mujoco.mj_fullM(model, data, full)
        pose = np.eye(4)
        pose[:3, :3] = data.site_xmat[site].reshape(3, 3)
        pose[:3, 3] = data.site_xpos[site]
        print(json.dumps({"T": pose.tolist(), "tau": data.qfrc_inverse.tolist(),
                          "M": full.tolist()}), flush=True)


if __name__ == "__main__":
    if len(sys.argv) != 3 or sys.argv[1] not in ("pinocchio", "mujoco"):
        sys.exit("usage: model_peers.py pinocchio|mujoco FILE")
    (pinocchio_peer if sys.argv[1] == "pinocchio" else mujoco_peer)(sys.argv[2])
