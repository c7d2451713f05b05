"""A client of the openpuma network API (puma/<arm>/...), on the `eclipse-zenoh` package.

Every message is JSON with "version": 1; see the README's "Network API" section for the fields.
Only the Python standard library and eclipse-zenoh are needed.
"""

import json
import threading
import time
import uuid

import zenoh

API_VERSION = 1


class PumaError(Exception):
    """A task failed: `code`, `field` and `message` as the node replied them."""

    def __init__(self, reply):
        err = reply.get("error") or {}
        self.code = err.get("code")
        self.field = err.get("field")
        self.reply = reply
        super().__init__(f"{reply.get('task')}: {err.get('code')}"
                         f"{' (' + err['field'] + ')' if err.get('field') else ''}: {err.get('message')}")


class PumaClient:
    """Connects to a node (by default `puma serve` on tcp/127.0.0.1:7447)."""

    def __init__(self, endpoint="tcp/127.0.0.1:7447", arm="puma560", user=None, password=None,
                 watch=True):
        conf = zenoh.Config()
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
        conf.insert_json5("scouting/multicast/enabled", "false")
        if user is not None:
            conf.insert_json5("transport/auth/usrpwd/user", json.dumps(user))
            conf.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
        self.session = zenoh.open(conf)
        self.arm = arm
        self.client_id = "py-" + uuid.uuid4().hex[:12]
        # While this token lives, the task node knows the client is there; if the process dies,
        # the token goes and the client's tasks are cancelled (the arm stops in a controlled way).
        self._token = self.session.liveliness().declare_token(self.key(f"clients/{self.client_id}")) if watch else None
        self._state = None
        self._state_lock = threading.Lock()
        self._state_listeners = []
        self._state_sub = self.session.declare_subscriber(self.key("state"), self._on_state)
        self._teleop = self.session.declare_publisher(self.key("teleop"))

    def key(self, tail):
        return f"puma/{self.arm}/{tail}"

    def _on_state(self, sample):
        received_ns = time.time_ns()
        try:
            state = json.loads(sample.payload.to_string())
        except ValueError:
            return
        with self._state_lock:
            # Keep the newest by publication stamp: a late, older sample is ignored.
            if (self._state is None
                    or state.get("published_unix_ns", 0) >= self._state.get("published_unix_ns", 0)):
                self._state = state
            listeners = list(self._state_listeners)
        for f in listeners:
            f(state, received_ns)

    def state(self, timeout_s=5.0):
        """The newest published state (waits for the first)."""
        deadline = time.time() + timeout_s
        while time.time() < deadline:
            with self._state_lock:
                if self._state is not None:
                    return self._state
            time.sleep(0.01)
        raise TimeoutError(f"no state on {self.key('state')} within {timeout_s} s")

    def on_state(self, callback):
        """Calls callback(state, received_unix_ns) for every state message."""
        with self._state_lock:
            self._state_listeners.append(callback)

    def request(self, task, body=None, timeout_s=60.0, raw=None):
        """Runs a task and returns its outcome (a dict); raises PumaError if it failed.
        `raw` sends bytes as they are (for testing the node's input checks)."""
        if raw is None:
            message = {"version": API_VERSION, "client_id": self.client_id}
            message.update(body or {})
            raw = json.dumps(message)
        replies = self.session.get(self.key(f"task/{task}"), payload=raw, timeout=timeout_s)
        for reply in replies:
            if reply.ok is not None:
                outcome = json.loads(reply.ok.payload.to_string())
                if not outcome.get("ok"):
                    raise PumaError(outcome)
                return outcome
            raise RuntimeError(f"{task}: error reply {reply.err.payload.to_string()}")
        raise TimeoutError(f"{task}: no reply within {timeout_s} s (no task node, or not allowed)")

    def calibrate(self):
        return self.request("calibrate", timeout_s=300.0)

    def home(self, pose="ready", **extra):
        return self.request("home", dict(pose=pose, **extra))

    def move_joints(self, q_rad, **extra):
        return self.request("move", dict(joint_rad=list(q_rad), **extra))

    def move_pose(self, position_m, oat_deg, frame="base", **extra):
        return self.request("move", dict(position_m=list(position_m), oat_deg=list(oat_deg),
                                         frame=frame, **extra))

    def plan(self, knots):
        return self.request("plan", {"knots": knots})["plan"]

    def follow(self, plan, timeout_s=None):
        duration = plan.get("duration_s", 10.0)
        return self.request("follow", {"path": plan["path"]}, timeout_s=timeout_s or duration * 3 + 30)

    def controller(self, name, **gains):
        return self.request("controller", dict(name=name, **gains))

    def stop(self):
        return self.request("stop")

    def teleop(self, twist):
        """One teleoperation command: tool velocity [vx, vy, vz] m/s, [wx, wy, wz] rad/s in base
        axes. Send at least every 100 ms while moving; silence stops the arm."""
        self._teleop.put(json.dumps({"version": API_VERSION, "twist": list(twist)}))

    def close(self):
        if self._token is not None:
            self._token.undeclare()
        self.session.close()
