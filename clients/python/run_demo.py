"""Calibrate, run the paper's Table 2 trajectory with both paper controllers (pd, ct), print
the evaluations, and stream a short teleoperation; against `puma serve`.

    python3 clients/python/run_demo.py [--endpoint tcp/127.0.0.1:7447] [--knots examples/table2.json]

Prints one JSON summary line at the end. Exits 0 if everything went as the paper says, 1 if a
result is off, and 3 if a task failed (a fault of the arm, a refusal, no answer): the last
line then names the task, the error code and the reason, e.g. `fault: follow: fault: the
motion ended early: amplifier-fault`.
"""

import argparse
import json
import math
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from puma_client import PumaClient, PumaError  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))


def rms(values):
    return math.sqrt(sum(v * v for v in values) / len(values))


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--endpoint", default="tcp/127.0.0.1:7447")
    parser.add_argument("--arm", default="puma560")
    parser.add_argument("--knots", default=os.path.join(HERE, "..", "..", "examples", "table2.json"))
    parser.add_argument("--user")
    parser.add_argument("--password")
    args = parser.parse_args()

    try:
        with PumaClient(args.endpoint, args.arm, args.user, args.password) as client:
            return demo(client, args)
    except PumaError as e:
        # The arm faulted, or a task was refused or failed: say which and why, and fail.
        print(f"{e.code or 'error'}: {e}", flush=True)
        return 3
    except TimeoutError as e:
        print(f"timeout: {e}", flush=True)
        return 3


def demo(client, args):
    summary = {}
    state = client.state(timeout_s=10.0)
    print(f"connected: arm {args.arm} is {state['state']}, controller {state['controller']}")

    cal = client.calibrate()["calibration"]
    print("calibrated" + (" (already)" if cal["already_calibrated"] else f" in {cal['duration_s']:.2f} s"))

    # Bad input gets a precise error and changes nothing.
    try:
        client.move_joints([0.0, 0.0, 0.0])
        raise SystemExit("a 3-joint move was accepted")
    except PumaError as e:
        print(f"refused as expected: {e}")
        summary["refusal"] = e.code

    with open(args.knots) as f:
        knots = json.load(f)
    plan = client.plan(knots)
    print(f"plan: {len(plan['knots'])} knots, {plan['duration_s']:.2f} s, peak torque "
          + ", ".join(f"{t:.1f}" for t in plan["peak_torque_nm"]) + " N m")
    summary["plan_duration_s"] = plan["duration_s"]

    summary["controllers"] = {}
    for name in ("pd", "ct"):
        client.controller(name)
        outcome = client.follow(plan)
        e = outcome["evaluation"]
        arm_rms_mrad = 1e3 * rms(e["rms_error_rad"][:3])
        print(f"{name}: {e['duration_s']:.2f} s, RMS error joints 1-3 {arm_rms_mrad:.2f} mrad, "
              f"final position error {1e3 * e['final_position_error_m']:.2f} mm, "
              f"peak torque {max(e['peak_torque_nm']):.1f} N m, energy {e['energy_j']:.1f} J, "
              f"max lateness {e['timing']['max_lateness_us']:.0f} us")
        print(json.dumps(e))
        summary["controllers"][name] = {"rms_error_mrad_joints_1_3": arm_rms_mrad,
                                        "final_position_error_m": e["final_position_error_m"],
                                        "energy_j": e["energy_j"]}

    # Teleoperation: from a well-conditioned pose, 2 cm/s along +y for one second, then
    # silence: the dead-man stops the arm.
    client.move_joints([0.1, 0.9, -2.6, 0.2, 0.8, 0.1])
    start = client.state()["q_des_rad"]
    for _ in range(50):
        client.teleop([0.0, 0.02, 0.0, 0.0, 0.0, 0.0])
        time.sleep(0.02)
    streaming = client.state()["state"]
    time.sleep(0.6)
    after = client.state()
    moved = max(abs(a - b) for a, b in zip(after["q_des_rad"], start))
    print(f"teleop: {streaming} while streaming; then {after['state']} "
          f"(stop cause {after['motion']['stop_cause']}), joints moved up to {moved:.4f} rad")
    summary["teleop"] = {"state_while_streaming": streaming, "state_after": after["state"],
                         "stop_cause": after["motion"]["stop_cause"], "moved_rad": moved}

    ok = (summary["controllers"]["ct"]["rms_error_mrad_joints_1_3"]
          < summary["controllers"]["pd"]["rms_error_mrad_joints_1_3"]
          and streaming == "streaming" and after["state"] == "holding"
          and after["motion"]["stop_cause"] == "deadman-timeout" and moved > 0.005)
    summary["ok"] = ok
    print(json.dumps(summary))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
