#!/usr/bin/env bash
# The servo loop's timing next to the machine's floor, in one run, side by side: cyclictest (one
# SCHED_FIFO thread sleeping on absolute deadlines, bench/peers/cyclictest/run.sh) and
# `puma servo-stats --realtime` (the full computed-torque controller on the simulated arm, paced
# to the wall clock, following the test motion), at the same SCHED_FIFO priority (80), both with
# mlockall and a zero /dev/cpu_dma_latency request, both pinned to the same CPU: 1 kHz for 20 s,
# then 10 kHz for 5 s, each rate cyclictest first and the loop right after (same minute, same
# load). Prints a markdown table; the raw JSON lines go to bench/build/servo_vs_cyclictest-<stamp>.jsonl.
#
#   bash bench/servo_vs_cyclictest.sh
#
# Environment: CPU (1; "none" runs both unpinned), SECONDS_1K (20), SECONDS_10K (5).
# Installs Debian's rt-tests (cyclictest) with apt-get if missing; needs root for SCHED_FIFO.
# On a shared VM the tails are the host's: take figures when /proc/loadavg is low, and compare
# the two rows of one rate only.
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
CPU="${CPU:-1}"
S1K="${SECONDS_1K:-20}"
S10K="${SECONDS_10K:-5}"
cd "$HERE/.."

as_root() {
  if [ "$(id -u)" = 0 ]; then "$@"
  elif command -v sudo >/dev/null 2>&1; then sudo "$@"
  else echo "need root to run: $*" >&2; exit 1; fi
}
if ! command -v cyclictest >/dev/null 2>&1; then
  echo "cyclictest not found: installing Debian package rt-tests" >&2
  export DEBIAN_FRONTEND=noninteractive
  as_root apt-get install -y -q rt-tests >&2 || { as_root apt-get update -q >&2; as_root apt-get install -y -q rt-tests >&2; }
fi
command -v python3 >/dev/null 2>&1 || { echo "python3 is needed for the statistics" >&2; exit 1; }
cargo build --release -q -p puma-cli

STAMP="$(date -u +%Y%m%dT%H%M%SZ)"
mkdir -p "$HERE/build"
OUT="$HERE/build/servo_vs_cyclictest-$STAMP.jsonl"
: > "$OUT"
PIN_CT=(); PIN_LOOP=()
if [ "$CPU" != none ]; then
  [[ "$CPU" =~ ^[0-9]+$ ]] || { echo "CPU must be a CPU number or 'none', got '$CPU'" >&2; exit 2; }
  PIN_CT=(-a "$CPU"); PIN_LOOP=(--cpu "$CPU")
fi
echo "{\"started_utc\": \"$(date -u +%Y-%m-%dT%H:%M:%SZ)\", \"loadavg\": \"$(cat /proc/loadavg)\", \"cpu\": \"$CPU\", \"kernel\": \"$(uname -r)\", \"nproc\": $(nproc)}" >> "$OUT"
for run in "1000 $S1K" "10000 $S10K"; do
  read -r rate secs <<< "$run"
  echo "rate $rate Hz, $secs s: cyclictest" >&2
  CYCLICTEST_EXTRA="${PIN_CT[*]}" bash "$HERE/peers/cyclictest/run.sh" "$rate" "$secs" 2>/dev/null \
    | python3 -c 'import json,sys; d=json.load(sys.stdin); d["who"]="cyclictest"; print(json.dumps(d))' >> "$OUT"
  echo "rate $rate Hz, $secs s: servo loop" >&2
  # The watchdog is widened so a host stall does not end the measurement early; the stall
  # still shows in the statistics. The simulated plant stays on the wall clock
  # (--wall-clock-plant): deadlines are absolute and skipped after a stall, as cyclictest's
  # are, rather than the schedule moving on from the stall.
  ./target/release/puma servo-stats --realtime --wall-clock-plant "${PIN_LOOP[@]}" --rate "$rate" --seconds "$secs" \
    --controller ct-full --motion --watchdog-ms 1000 --json \
    | python3 -c 'import json,sys; d=json.load(sys.stdin); d["who"]="loop"; d["seconds"]='"$secs"'; print(json.dumps(d))' >> "$OUT"
done
echo "{\"ended_utc\": \"$(date -u +%Y-%m-%dT%H:%M:%SZ)\", \"loadavg\": \"$(cat /proc/loadavg)\"}" >> "$OUT"
python3 "$HERE/servo_vs_cyclictest_table.py" "$OUT"
echo "raw: $OUT" >&2
