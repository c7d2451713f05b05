#!/usr/bin/env bash
# The fault campaign through the command line: every injectable fault on every joint, at three
# seeded random times during the test motion, with pd, ct and ct-full:
#   puma servo-stats --motion --seconds 6 --controller C --inject F --log DIR --json
# Each run must exit non-zero with the fault named in the JSON and the arm followed to rest
# (a dead index channel after calibration changes nothing and exits zero), and the tick log's
# last row must have every joint at rest. A collision that nothing found counts as safe only
# when the tick log shows the arm within 0.1 rad of its path throughout (the library campaign's
# rule: an obstacle that stops a slow joint held by stiction is, to any model, friction); such
# runs are listed. Prints a summary table; exits non-zero if any run is not safe. Needs cargo
# and python3 (the machine has both).
#
#   bench/fault_campaign.sh [--io IO] [--repeats N]
#
# --io runs every case on that arm (`mesa-emulator`: through the emulated 7I97T over UDP, in wall
# time, about 9 s a run); --repeats is the number of seeded times per fault, joint and
# controller (3 by default; the same times' first N as with 3).
set -euo pipefail
cd "$(dirname "$0")/.."
IO=sim
REPEATS=3
while [ $# -gt 0 ]; do
    case "$1" in
        --io) IO="$2"; shift 2 ;;
        --repeats) REPEATS="$2"; shift 2 ;;
        *) echo "usage: $0 [--io IO] [--repeats N]" >&2; exit 2 ;;
    esac
done
cargo build --release -p puma-cli >&2
PUMA=target/release/puma
OUT=$(mktemp -d)
trap 'rm -rf "$OUT"' EXIT
python3 - "$PUMA" "$OUT" "$IO" "$REPEATS" <<'PY'
import json, random, subprocess, sys, csv, collections
puma, out, io, repeats = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
rng = random.Random(560)
kinds = ["encoder-stuck", "encoder-jump", "pot-open", "amp-fault", "dac-stuck",
         "power-loss", "estop", "collision", "index-missing"]
per_joint = lambda k: k not in ("power-loss", "estop")
runs, unsafe, unseen = 0, [], []
table = collections.defaultdict(lambda: [0, 0, set()])
for kind in kinds:
    for joint in (range(1, 7) if per_joint(kind) else [None]):
        for controller in ("pd", "ct", "ct-full"):
            for r in range(3):
                t = rng.uniform(3.0, 7.5)
                if r >= repeats:
                    continue
                spec = f"{kind}:{joint}@{t:.3f}" if joint else f"{kind}@{t:.3f}"
                log = f"{out}/{runs}"
                p = subprocess.run([puma, "servo-stats", "--io", io, "--motion", "--seconds", "6",
                                    "--controller", controller, "--inject", spec,
                                    "--log", log, "--json"],
                                   capture_output=True, text=True, timeout=300)
                runs += 1
                row = table[kind]
                row[0] += 1
                why = None
                try:
                    j = json.loads(p.stdout)
                except ValueError:
                    j, why = {}, f"no JSON: {p.stderr.strip()[:200]}"
                rec = j.get("last_fault")
                if why is None and kind == "index-missing":
                    if p.returncode != 0:
                        why = f"a dead index channel after calibration faulted: {j.get('state')}"
                elif why is None:
                    name = "emergency-stop" if j.get("state") == "emergency-stop" else (j.get("fault") or {}).get("name")
                    if kind == "collision" and p.returncode == 0 and not name:
                        with open(f"{log}/run.csv") as f:
                            rows = list(csv.DictReader(f))
                        worst = max(abs(float(r[f"error{k}"])) for r in rows
                                    if r["state"] in ("moving", "holding") for k in range(1, 7))
                        if worst < 0.1:
                            unseen.append(f"{spec} {controller}: largest tracking error {worst:.3f} rad")
                        else:
                            why = f"unseen collision took the arm {worst:.3f} rad off its path"
                    elif p.returncode == 0 or not name:
                        why = f"no fault named (exit {p.returncode}, state {j.get('state')})"
                    elif not rec or not rec.get("at_rest"):
                        why = "not followed to rest"
                    else:
                        row[2].add(name)
                        with open(f"{log}/run.csv") as f:
                            rows = list(csv.DictReader(f))
                        moving = [k for k in range(1, 7) if abs(float(rows[-1][f"qd{k}"])) >= 0.01]
                        if moving:
                            why = f"joints {moving} moving in the log's last row"
                if why:
                    unsafe.append(f"{spec} {controller}: {why}")
                else:
                    row[1] += 1
                subprocess.run(["rm", "-rf", log])
print(f"fault campaign through the command line (--io {io}): {runs} runs, {runs - len(unsafe)} safe")
print("| fault | runs | safe | causes named |")
print("|---|---|---|---|")
for kind in kinds:
    n, ok, causes = table[kind]
    print(f"| {kind} | {n} | {ok} | {', '.join(sorted(causes)) or '-'} |")
for u in unseen:
    print("collision unseen, arm within 0.1 rad of its path:", u)
for u in unsafe:
    print("NOT SAFE:", u)
sys.exit(1 if unsafe else 0)
PY
