"""The soak's client: calibrate, then 4 s joint moves back and forth until the time is up.
Prints one line per minute and a summary; exits non-zero if any move ended in a fault."""
import sys
import time

sys.path.insert(0, "clients/python")
from puma_client import PumaClient, PumaError  # noqa: E402

endpoint, total_s = sys.argv[1], float(sys.argv[2])
arm = PumaClient(endpoint)
faults, moves = [], 0
try:
    for _ in range(100):
        try:
            arm.state(timeout_s=1.0)
            break
        except TimeoutError:
            time.sleep(0.2)
    arm.calibrate()
    arm.home("ready")
    a = [0.6, 1.2, -1.9, 0.4, 0.5, 0.3]
    b = [-0.6, 0.9, -1.4, -0.4, -0.5, -0.3]
    started = time.time()
    last_report = started
    while time.time() - started < total_s:
        goal = a if moves % 2 == 0 else b
        try:
            arm.move_joints(goal, duration_s=4.0)
            moves += 1
        except PumaError as e:
            faults.append(f"t = {time.time() - started:.0f} s: {e}")
            print("FAULT:", e, flush=True)
            break
        if time.time() - last_report >= 60:
            last_report = time.time()
            st = arm.state()
            print(f"{last_report - started:6.0f} s: {moves} moves, {len(faults)} faults, "
                  f"state {st.get('state')}, log_dropped {st.get('log_dropped')}", flush=True)
    st = arm.state()
    print(f"soak: {time.time() - started:.0f} s, {moves} moves, {len(faults)} faults, "
          f"log_dropped {st.get('log_dropped')}")
finally:
    arm.close()
sys.exit(1 if faults else 0)
