#!/usr/bin/env bash
# cyclictest timing floor of this machine (see README.md).
#
#   bash bench/peers/cyclictest/run.sh [RATE_HZ] [SECONDS]     # defaults: 1000 10
#
# One cyclictest thread, SCHED_FIFO priority 80, mlockall, clock_nanosleep on
# absolute deadlines every 1e6/RATE_HZ us, for SECONDS s, every sample in a
# 1 us histogram; stats.py turns it into one JSON line on stdout.  Progress
# and cyclictest's own chatter go to stderr; the raw files stay in
# build/<UTC stamp>-<rate>hz-<s>s/ (gitignored).
#
# Installs Debian's rt-tests with apt-get if cyclictest is missing (needs root
# or sudo).  If SCHED_FIFO is refused, it runs SCHED_OTHER instead and says so
# in the JSON ("policy": "SCHED_OTHER", "fallback": ...); see fake_rtcheck.c.
#
# Environment: PRIORITY (80), HIST_MAX_US (20000), LATE_US (200),
#              OUT_DIR (build/...), CYCLICTEST_EXTRA (extra args, e.g. "-a 1").
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
PYTHON="${PYTHON:-python3}"
RATE="${1:-1000}"
SECS="${2:-10}"
PRIORITY="${PRIORITY:-80}"
HIST_MAX_US="${HIST_MAX_US:-20000}"
LATE_US="${LATE_US:-200}"

log() { echo "[cyclictest-bench] $*" >&2; }
die() { log "error: $*"; exit 1; }

[[ "$RATE" =~ ^[1-9][0-9]*$ ]] || die "RATE_HZ must be a positive integer, got '$RATE'"
[[ "$SECS" =~ ^[1-9][0-9]*$ ]] || die "SECONDS must be a positive integer, got '$SECS'"
(( 1000000 % RATE == 0 )) || die "RATE_HZ must divide 1000000 (cyclictest's -i is in whole us)"
INTERVAL_US=$(( 1000000 / RATE ))

as_root() {
  if [ "$(id -u)" = 0 ]; then "$@"
  elif command -v sudo >/dev/null 2>&1; then sudo "$@"
  else die "need root to run: $*"; fi
}

# ---- install --------------------------------------------------------------
if ! command -v cyclictest >/dev/null 2>&1; then
  log "cyclictest not found: installing Debian package rt-tests"
  export DEBIAN_FRONTEND=noninteractive
  if ! apt-cache show rt-tests >/dev/null 2>&1 \
     || ! as_root apt-get install -y -q rt-tests >&2; then
    log "apt-get update, then install again"
    as_root apt-get update -q >&2
    as_root apt-get install -y -q rt-tests >&2
  fi
  command -v cyclictest >/dev/null 2>&1 || die "rt-tests installed but no cyclictest on PATH"
fi
CT="$(command -v cyclictest)"
CT_VERSION="$("$CT" --help 2>&1 | sed -n 's/^cyclictest V *//p' | head -n1 || true)"
PKG_VERSION="$(dpkg-query -W -f='${Version}' rt-tests 2>/dev/null || echo unknown)"
PREEMPT=""
if [ -r /sys/kernel/debug/sched/preempt ]; then
  # Readable but refused when debugfs is mounted without the scheduler's permission.
  PREEMPT="$(cat /sys/kernel/debug/sched/preempt 2>/dev/null || true)"   # e.g. "none (voluntary) full"
elif dmesg >/dev/null 2>&1; then
  PREEMPT="$(dmesg | sed -n 's/.*Dynamic Preempt: *//p' | tail -n1 || true)"
fi

STAMP="$(date -u +%Y%m%dT%H%M%SZ)"
OUT="${OUT_DIR:-$HERE/build/$STAMP-${RATE}hz-${SECS}s}"
mkdir -p "$OUT"
HIST="$OUT/hist.txt"; CTJSON="$OUT/cyclictest.json"; CTLOG="$OUT/cyclictest.log"

# ---- run ------------------------------------------------------------------
# Absolute deadlines and clock_nanosleep are cyclictest 2.x's defaults
# (-r would make it relative, -x use POSIX timers, -s sys_nanosleep); the old
# -n/--nanosleep flag no longer exists in 2.x.  -t1: one thread.
# -D: duration in s.  -q: summary only.  -h: 1 us buckets 0..HIST_MAX_US-1.
# --spike=LATE_US: also list (up to 1024) wake-ups > LATE_US with their
# CLOCK_MONOTONIC time, to see *when* the late ticks happen (diagnostic only).
COMMON=(-t1 -i "$INTERVAL_US" -D "$SECS" -q -h "$HIST_MAX_US"
        "--histfile=$HIST" "--json=$CTJSON" "--spike=$LATE_US")
read -r -a EXTRA <<< "${CYCLICTEST_EXTRA:-}"

OBS_POLICY=""; OBS_RTPRIO=""; VMLCK=""
run_ct() {   # run_ct ENV_PRELOAD ARGS... ; sets RC, CMDLINE, OBS_*, VMLCK
  local preload="$1"; shift
  local cmd=("$CT" "$@")
  CMDLINE="${cmd[*]}"; CMDLINE="${CMDLINE//$OUT/\$OUT}"
  rm -f "$HIST" "$CTJSON"
  MONO_START_US="$("$PYTHON" -c 'import time; print(time.clock_gettime_ns(time.CLOCK_MONOTONIC) // 1000)')"
  log "run: $CMDLINE${preload:+  (LD_PRELOAD=$preload)}"
  if [ -n "$preload" ]; then
    LD_PRELOAD="$preload" "${cmd[@]}" > "$CTLOG" 2>&1 &
  else
    "${cmd[@]}" > "$CTLOG" 2>&1 &
  fi
  local pid=$! i t tid="" stat rest f
  OBS_POLICY=""; OBS_RTPRIO=""; VMLCK=""
  # Read the measurement thread's real policy and rt_priority (fields 41 and
  # 40 of /proc/<pid>/task/<tid>/stat; the main thread is <pid>) 0.3 s after
  # it appears, when it has long since set its own policy.
  for (( i = 0; i < 100; i++ )); do
    [ -z "$tid" ] || break
    sleep 0.02
    kill -0 "$pid" 2>/dev/null || break
    for t in /proc/"$pid"/task/*; do
      [ "${t##*/}" = "$pid" ] || { tid="${t##*/}"; break; }
    done
  done
  if [ -n "$tid" ]; then
    sleep 0.3
    if stat="$(cat /proc/"$pid"/task/"$tid"/stat 2>/dev/null)"; then
      rest="${stat##*) }"
      read -r -a f <<< "$rest"
      OBS_RTPRIO="${f[37]:-}"; OBS_POLICY="${f[38]:-}"
      VMLCK="$(awk '/^VmLck:/ {print $2}' /proc/"$pid"/status 2>/dev/null || true)"
    fi
  fi
  RC=0; wait "$pid" || RC=$?
  sed 's/^/[cyclictest] /' "$CTLOG" >&2
}

LOAD_START="$(cat /proc/loadavg)"; CPU_START="$(head -n1 /proc/stat)"
STARTED="$(date -u +%Y-%m-%dT%H:%M:%SZ)"
POLICY=SCHED_FIFO; PRIO="$PRIORITY"; MLOCK=true; FALLBACK=""
MLOCK_ARGS=(-m)
run_ct "" "${COMMON[@]}" -p "$PRIORITY" --policy=fifo "${MLOCK_ARGS[@]}" "${EXTRA[@]}"

if [ "$RC" != 0 ] && grep -qiE 'mlockall|cannot allocate memory' "$CTLOG"; then
  log "mlockall refused: running without -m"
  MLOCK=false; MLOCK_ARGS=(); FALLBACK="mlockall refused"
  run_ct "" "${COMMON[@]}" -p "$PRIORITY" --policy=fifo "${EXTRA[@]}"
fi

if [ "$RC" != 0 ] && grep -qE 'Unable to change scheduling policy|failed to set priority' "$CTLOG"; then
  # cyclictest's start-up check_privs() insists on being allowed SCHED_FIFO
  # even for --policy=other; the shim lets that probe pass (fake_rtcheck.c).
  log "SCHED_FIFO refused: measuring as SCHED_OTHER (nice 0) instead"
  POLICY=SCHED_OTHER; PRIO=0
  FALLBACK="${FALLBACK:+$FALLBACK; }SCHED_FIFO refused ($(grep -m1 -E 'Unable to change|failed to set' "$CTLOG"))"
  SHIM="$HERE/build/fake_rtcheck.so"
  if [ ! -f "$SHIM" ] || [ "$HERE/fake_rtcheck.c" -nt "$SHIM" ]; then
    mkdir -p "$HERE/build"
    cc -shared -fPIC -O2 -o "$SHIM" "$HERE/fake_rtcheck.c" -ldl >&2 \
      || die "SCHED_FIFO refused and no C compiler for the SCHED_OTHER shim"
  fi
  run_ct "$SHIM" "${COMMON[@]}" --policy=other "${MLOCK_ARGS[@]}" "${EXTRA[@]}"
  if [ "$RC" != 0 ] && [ "$MLOCK" = true ] && grep -qiE 'mlockall|cannot allocate memory' "$CTLOG"; then
    log "mlockall refused too: running without -m"
    MLOCK=false; FALLBACK="$FALLBACK; mlockall refused"
    run_ct "$SHIM" "${COMMON[@]}" --policy=other "${EXTRA[@]}"
  fi
fi
LOAD_END="$(cat /proc/loadavg)"; CPU_END="$(head -n1 /proc/stat)"
DMA_LAT="$(sed -n 's|^# /dev/cpu_dma_latency set to *||p' "$CTLOG" | head -n1)"

[ "$RC" = 0 ] || die "cyclictest exited with $RC (log: $CTLOG)"
[ -s "$HIST" ] && [ -s "$CTJSON" ] || die "cyclictest wrote no histogram/json (log: $CTLOG)"
[ -n "$OBS_POLICY" ] || log "warning: could not observe the measurement thread's policy"

"$PYTHON" "$HERE/stats.py" \
  --histfile "$HIST" --ct-json "$CTJSON" \
  --rate-hz "$RATE" --seconds "$SECS" --interval-us "$INTERVAL_US" \
  --hist-max-us "$HIST_MAX_US" --late-us "$LATE_US" \
  --policy "$POLICY" --priority "$PRIO" --mlock "$MLOCK" \
  --observed-policy "$OBS_POLICY" --observed-rtprio "$OBS_RTPRIO" --vmlck-kb "$VMLCK" \
  --version "$CT_VERSION" --package-version "$PKG_VERSION" \
  --cmdline "$CMDLINE" --fallback "$FALLBACK" --started-utc "$STARTED" \
  --loadavg-start "$LOAD_START" --loadavg-end "$LOAD_END" --preempt "$PREEMPT" \
  --log "$CTLOG" --mono-start-us "$MONO_START_US" \
  --cpu-dma-latency "$DMA_LAT" --proc-stat-start "$CPU_START" --proc-stat-end "$CPU_END" \
  | tee "$OUT/result.json"
