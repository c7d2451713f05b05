#!/usr/bin/env bash
# Instructions per call of the model's dynamics routines, counted by valgrind's cachegrind:
# (instructions of N calls - instructions of 0 calls) / N, from the dynamics_calls example. A
# count is the same on a busy machine as on a quiet one, so it shows what a change did where
# times vary by a third from run to run. Needs valgrind (Debian: apt-get install valgrind).
#
#   bash bench/instruction_counts.sh            # this tree
#   CALLS=50000 bash bench/instruction_counts.sh
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
command -v valgrind > /dev/null || { echo "needs valgrind (apt-get install valgrind)" >&2; exit 1; }
cargo build --release --quiet -p puma-model --example dynamics_calls --manifest-path "$ROOT/Cargo.toml"
BIN="${CARGO_TARGET_DIR:-$ROOT/target}/release/examples/dynamics_calls"
CALLS="${CALLS:-20000}"
count() {
  valgrind --tool=cachegrind --cache-sim=no --cachegrind-out-file=/dev/null "$BIN" "$1" "$2" 2>&1 \
    | awk '/I *refs/ {gsub(",", "", $NF); print $NF}'
}
printf '%-10s %s\n' routine instructions_per_call
for routine in rnea inertia gravity fdyn fdyn_aba; do
  base="$(count "$routine" 0)"
  total="$(count "$routine" "$CALLS")"
  printf '%-10s %d\n' "$routine" $(((total - base) / CALLS))
done
