#!/usr/bin/env bash
# The operator's page, measured (a benchmark, not a test): how long a fresh page takes to be
# ready (its view built and the first state shown), the state's latency from publication to the
# page (p50, p99, max over the run, the arm moving), and the web server's own CPU with that one
# page open. Release builds; `puma serve` without its page, the loop on CPU 1; `puma node web`
# (the web server in a process of its own, so that its CPU is its own) and headless Chromium
# on CPU 0.
#   bench/web_page.sh [SECONDS]      (default 60)
set -euo pipefail
cd "$(dirname "$0")/.."
DURATION=${1:-60}
cargo build --release -q -p puma-cli
free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }
ZPORT=$(free_port)
HTTP="127.0.0.1:$(free_port)"
target/release/puma serve --listen "tcp/127.0.0.1:$ZPORT" --no-http --cameras none --cpu 1 \
    --exit-after $((DURATION + 120)) 2> /tmp/web_bench_serve.log &
SERVE=$!
sleep 2
taskset -c 0 target/release/puma node web --connect "tcp/127.0.0.1:$ZPORT" --http "$HTTP" \
    --exit-after $((DURATION + 120)) 2> /tmp/web_bench_web.log &
WEB=$!
trap 'kill $SERVE $WEB 2>/dev/null || true' EXIT
sleep 2
taskset -c 0 python3 bench/web_page.py --url "http://$HTTP/" --web-pid "$WEB" --seconds "$DURATION"
