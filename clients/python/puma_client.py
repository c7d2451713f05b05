"""A client of the openpuma network API (puma/<arm>/...), on the `eclipse-zenoh` package.

Every message is JSON with "version": 1; see the README's "Network API" section for the fields.
Only the Python standard library and eclipse-zenoh are needed.

    with PumaClient("tcp/127.0.0.1:7447") as arm:
        arm.calibrate()
        arm.move_joints([0.1, 0.9, -2.6, 0.2, 0.8, 0.1])

Why the session must be closed, and how it always is: eclipse-zenoh runs a plain Python
callback given to `declare_subscriber` on a `threading.Thread` of its own (not a daemon) that
lives until the subscriber is undeclared. The interpreter joins every such thread at exit
(`threading._shutdown`) before it runs any `atexit` hook, so a script that ended without
closing its session, e.g. on an uncaught exception, never exited. This client therefore takes
its state samples from a Zenoh channel on a daemon thread of its own, which never holds the
interpreter, and closes every session still open in an `atexit` hook (the liveliness token
goes at once, so the task node cancels the client's tasks). `close()` may be called any number
of times, from any thread; `with PumaClient(...) as arm:` calls it on every way out.
"""

import atexit
import json
import threading
import time
import traceback
import uuid
import weakref

import zenoh

API_VERSION = 1
# State samples buffered between Zenoh and this client's reader thread: as many as Zenoh's own
# default callback channel holds (a full channel makes Zenoh wait; nothing is dropped).
STATE_QUEUE = 256

# Every client not yet closed, closed at interpreter exit (weak: a client that is garbage
# collected is closed by its finalizer instead).
_open_clients = weakref.WeakSet()


@atexit.register
def _close_open_clients():
    for client in list(_open_clients):
        client.close()


class PumaError(Exception):
    """A task failed: `code`, `field` and `message` as the node replied them."""

    def __init__(self, reply):
        err = reply.get("error") or {}
        self.code = err.get("code")
        self.field = err.get("field")
        self.reply = reply
        super().__init__(f"{reply.get('task')}: {err.get('code')}"
                         f"{' (' + err['field'] + ')' if err.get('field') else ''}: {err.get('message')}")


def _read_states(client_ref, subscriber):
    """The reader thread: hands each state sample to its client. Ends when the subscriber is
    undeclared (recv() then raises) or the client is gone."""
    while True:
        try:
            sample = subscriber.recv()
        except Exception:
            return
        client = client_ref()
        if client is None:
            return
        client._on_state(sample)
        del client


class PumaClient:
    """Connects to a node (by default `puma serve` on tcp/127.0.0.1:7447). Use it as a context
    manager (`with PumaClient(...) as arm:`) or call `close()`; a client left open is closed at
    interpreter exit."""

    def __init__(self, endpoint="tcp/127.0.0.1:7447", arm="puma560", user=None, password=None,
                 watch=True):
        conf = zenoh.Config()
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
        conf.insert_json5("scouting/multicast/enabled", "false")
        if user is not None:
            conf.insert_json5("transport/auth/usrpwd/user", json.dumps(user))
            conf.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
        self.arm = arm
        self.client_id = "py-" + uuid.uuid4().hex[:12]
        self._close_lock = threading.Lock()
        self._closed = False
        self._state = None
        self._state_lock = threading.Lock()
        self._state_listeners = []
        self._token = None
        self._state_sub = None
        self._reader = None
        self.session = zenoh.open(conf)
        _open_clients.add(self)
        try:
            # While this token lives, the task node knows the client is there; if the process
            # dies, the token goes and the client's tasks are cancelled (the arm stops in a
            # controlled way).
            if watch:
                self._token = self.session.liveliness().declare_token(
                    self.key(f"clients/{self.client_id}"))
            # A channel, not a callback: see the module's docstring.
            self._state_sub = self.session.declare_subscriber(
                self.key("state"), zenoh.handlers.FifoChannel(STATE_QUEUE))
            self._teleop = self.session.declare_publisher(self.key("teleop"))
            # The thread holds the client weakly, so a forgotten client can still be collected.
            self._reader = threading.Thread(target=_read_states,
                                            args=(weakref.ref(self), self._state_sub),
                                            name=f"puma-client-{self.client_id}", daemon=True)
            self._reader.start()
        except BaseException:
            self.close()
            raise

    def __enter__(self):
        return self

    def __exit__(self, *_exc):
        self.close()
        return False

    def __del__(self):
        # A client dropped without close() is closed when it is collected (nothing but weak
        # references to it are kept, by the reader thread and the exit hook).
        try:
            self.close()
        except Exception:
            pass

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
            try:
                f(state, received_ns)
            except Exception:
                # A failing listener must not end the reader (the state would freeze): report
                # it and go on.
                traceback.print_exc()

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
        self._check_open()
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

    def move_required(self, require, joint_rad=None, position_m=None, oat_deg=None, frame="base",
                      **extra):
        """A move that states requirements instead of an algorithm, e.g. require=
        {"final_position_error_m": 0.001, "duration_s": 8}: the task node's coordinator chooses
        the controller and the speed. Give joint_rad, or position_m with oat_deg. The outcome's
        "coordinator" says what was chosen and why, and what the move taught."""
        body = dict(require=dict(require), **extra)
        if joint_rad is not None:
            body["joint_rad"] = list(joint_rad)
        else:
            body.update(position_m=list(position_m), oat_deg=list(oat_deg), frame=frame)
        return self.request("move", body)

    def history(self, timeout_s=30.0, **query):
        """The tasks in the task node's history that match `query` (task, controller,
        since_unix_s, until_unix_s, ok, limit: the newest 100 unless limit says otherwise, at
        most 1000), oldest first, each as `puma history --json` prints it."""
        raw = json.dumps({"version": API_VERSION, **query})
        return self.request("history", raw=raw, timeout_s=timeout_s)["tasks"]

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
        self._check_open()
        self._teleop.put(json.dumps({"version": API_VERSION, "twist": list(twist)}))

    def close(self):
        """Undeclares the token (the task node cancels this client's tasks) and closes the
        session. Idempotent; safe from any thread and at interpreter exit."""
        with self._close_lock:
            if self._closed:
                return
            self._closed = True
        _open_clients.discard(self)
        session = getattr(self, "session", None)
        if session is None:
            return
        for entity in (self._token, self._state_sub):
            if entity is not None:
                try:
                    entity.undeclare()
                except Exception:
                    # Already gone with a closed session: nothing left to undeclare.
                    pass
        try:
            session.close()
        except Exception:
            pass
        reader = self._reader
        if reader is not None and reader is not threading.current_thread():
            # The subscriber is gone, so recv() ends; bounded in case a state listener hangs.
            reader.join(timeout=2.0)

    def _check_open(self):
        if self._closed:
            raise RuntimeError(f"PumaClient {self.client_id}: used after close()")

    @property
    def closed(self):
        return self._closed
