#!/usr/bin/env bash
# What ran on the CPU while the servo loop was late: runs `puma servo-stats --realtime` (or any
# command given after `--`) under the kernel's tracing interface (sched_switch/sched_wakeup/
# migrations, hard and soft interrupts, hrtimers, local timer and IPI vectors, all on
# CLOCK_MONOTONIC), then bench/trace_late.py lists, for every wake-up of the loop thread that
# ran more than LATE_US after its deadline, where the time went (timer fired late, wake-up to
# run, preempted while spinning) and what held the CPU meanwhile. A diagnostic, not a benchmark:
# tracing itself costs a few microseconds per event.
#
#   bash bench/trace_late.sh [RATE_HZ] [SECONDS] [-- extra servo-stats flags]   # defaults 1000 10
#
# Environment: LATE_US (50), OUT_DIR (bench/build/trace-<stamp>), SPIN_US (the loop's spin
# before each deadline: the smaller of 150 us and a fifth of the period, as `puma_hw`).
# Needs root (tracefs); mounts tracefs if it is not mounted; on exit, events off and the
# clock and buffer size as they were.
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
RATE="${1:-1000}"
SECS="${2:-10}"
shift $(( $# >= 2 ? 2 : $# ))
[ "${1:-}" = "--" ] && shift
[[ "$RATE" =~ ^[1-9][0-9]*$ ]] || { echo "RATE_HZ must be a positive integer, got '$RATE'" >&2; exit 2; }
[[ "$SECS" =~ ^[1-9][0-9]*$ ]] || { echo "SECONDS must be a positive integer, got '$SECS'" >&2; exit 2; }
[ "$(id -u)" = 0 ] || { echo "trace_late.sh needs root for the kernel's tracing interface" >&2; exit 2; }
LATE_US="${LATE_US:-50}"
PERIOD_US=$(( 1000000 / RATE ))
SPIN_US="${SPIN_US:-$(( PERIOD_US / 5 < 150 ? PERIOD_US / 5 : 150 ))}"
STAMP="$(date -u +%Y%m%dT%H%M%SZ)"
OUT="${OUT_DIR:-$HERE/build/trace-$STAMP-${RATE}hz}"
mkdir -p "$OUT"

T=/sys/kernel/tracing
if [ ! -e "$T/trace" ]; then
  mount -t tracefs nodev "$T" 2>/dev/null || true
fi
if [ ! -e "$T/trace" ]; then
  T=/sys/kernel/debug/tracing
  [ -e "$T/trace" ] || mount -t debugfs none /sys/kernel/debug 2>/dev/null || true
fi
[ -e "$T/trace" ] || { echo "no tracefs at /sys/kernel/tracing or /sys/kernel/debug/tracing" >&2; exit 2; }

# Leave the tracing interface as found: events off, default clock, the buffer back to its size.
OLD_BUF_KB="$(cat "$T/buffer_size_kb" | tr -dc 0-9)"
cleanup() {
  echo 0 > "$T/tracing_on" 2>/dev/null || true
  echo > "$T/set_event" 2>/dev/null || true
  echo local > "$T/trace_clock" 2>/dev/null || true
  echo > "$T/trace" 2>/dev/null || true
  [ -n "$OLD_BUF_KB" ] && echo "$OLD_BUF_KB" > "$T/buffer_size_kb" 2>/dev/null || true
}
trap cleanup EXIT

cd "$HERE/.."
cargo build --release -q -p puma-cli

echo 0 > "$T/tracing_on"
echo mono > "$T/trace_clock"
echo 65536 > "$T/buffer_size_kb"
echo > "$T/trace"
EVENTS="sched:sched_switch sched:sched_wakeup sched:sched_migrate_task
irq:irq_handler_entry irq:irq_handler_exit irq:softirq_entry irq:softirq_exit
timer:hrtimer_start timer:hrtimer_expire_entry timer:hrtimer_expire_exit
irq_vectors:local_timer_entry irq_vectors:local_timer_exit
irq_vectors:reschedule_entry irq_vectors:reschedule_exit
irq_vectors:call_function_single_entry irq_vectors:call_function_single_exit
irq_vectors:call_function_entry irq_vectors:call_function_exit
irq_vectors:irq_work_entry irq_vectors:irq_work_exit"
: > "$T/set_event"
for e in $EVENTS; do
  echo "$e" >> "$T/set_event" 2>/dev/null || echo "event $e not available here" >&2
done
cat /proc/loadavg > "$OUT/loadavg-start"
echo 1 > "$T/tracing_on"
./target/release/puma servo-stats --realtime --rate "$RATE" --seconds "$SECS" \
  --controller ct-full --motion --watchdog-ms 1000 --json "$@" > "$OUT/servo-stats.json" &
PID=$!
wait "$PID" || true
echo 0 > "$T/tracing_on"
cat /proc/loadavg > "$OUT/loadavg-end"
cp "$T/trace" "$OUT/trace.txt"
cat "$T/per_cpu/cpu0/stats" "$T/per_cpu/cpu1/stats" 2>/dev/null | grep -i overrun > "$OUT/overruns" || true
echo "servo-stats: $(cat "$OUT/servo-stats.json")" >&2
echo "load: $(cat "$OUT/loadavg-start") -> $(cat "$OUT/loadavg-end"); trace in $OUT" >&2
python3 "$HERE/trace_late.py" --trace "$OUT/trace.txt" --pid "$PID" --spin-us "$SPIN_US" \
  --late-us "$LATE_US" | tee "$OUT/report.txt"
