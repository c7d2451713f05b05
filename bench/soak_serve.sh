#!/usr/bin/env bash
# Soak of `puma serve` on the simulated arm: continuous 4 s joint moves from a Python client for
# SECONDS (default 3600), then a report: moves done, faults seen, the loop's timing, the stalls
# the simulated plant waited through, and what the logs cost on disk per tick.
#   bench/soak_serve.sh [SECONDS] [extra puma serve options...]
# Needs cargo and python3 with the eclipse-zenoh package (clients/python/requirements.txt).
set -euo pipefail
cd "$(dirname "$0")/.."
SECONDS_TOTAL=${1:-3600}
shift || true
python3 -c "import zenoh" 2>/dev/null || pip install -q -r clients/python/requirements.txt
cargo build --release -p puma-cli >&2
LOG=$(mktemp -d)
PORT=$((20000 + RANDOM % 20000))
target/release/puma serve --listen "tcp/127.0.0.1:$PORT" --log-dir "$LOG" "$@" \
    > "$LOG/serve.out" 2> "$LOG/serve.err" &
SERVE=$!
trap 'kill -TERM $SERVE 2>/dev/null || true; wait $SERVE 2>/dev/null || true' EXIT
python3 bench/soak_client.py "tcp/127.0.0.1:$PORT" "$SECONDS_TOTAL"
kill -TERM $SERVE
wait $SERVE || true
trap - EXIT
echo "serve's summary:"; tail -n 5 "$LOG/serve.out" "$LOG/serve.err"
BYTES=$(du -sb "$LOG" | cut -f1)
echo "logs: $BYTES bytes in $LOG ($(ls "$LOG" | tr '\n' ' '))"
