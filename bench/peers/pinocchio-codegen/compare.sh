#!/usr/bin/env bash
# openpuma's model against Pinocchio's generated code in the same run: ROUNDS alternations of
# `puma bench --json` and the generated-code benchmark, both on the same CPU, then a table of
# the medians over the rounds, the ratios and each routine's worst round.
#
#   bash bench/peers/pinocchio-codegen/run.sh             # once: build the generated code
#   ROUNDS=5 CPU=1 bash bench/peers/pinocchio-codegen/compare.sh
#
# One JSON line per round lands in build/compare-<time>.jsonl; the table is printed (and kept
# next to it as .md). Both programs pick their inputs at random within the joint limits.
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/../../.." && pwd)"
BUILD_DIR="${BUILD_DIR:-$HERE/build}"
if [ ! -x "$BUILD_DIR/pin_cg_bench" ]; then
  echo "no build/pin_cg_bench: build it first with bash $HERE/run.sh" >&2
  exit 1
fi
cargo build --release --quiet -p puma-cli --manifest-path "$ROOT/Cargo.toml"
PUMA="$ROOT/target/release/puma"
CPU="${CPU:-1}"
pinned() {
  if command -v taskset > /dev/null; then taskset -c "$CPU" "$@"; else "$@"; fi
}
OUT="$BUILD_DIR/compare-$(date -u +%Y%m%dT%H%M%SZ).jsonl"
for ((r = 1; r <= ${ROUNDS:-3}; r++)); do
  load="$(cut -d' ' -f1 /proc/loadavg)"
  echo "round $r: load $load" >&2
  puma_json="$(pinned "$PUMA" bench --json)"
  cg_json="$(pinned "$BUILD_DIR/pin_cg_bench" --ncalls "${NCALLS:-300000}" \
    --cflags "${CG_CFLAGS:--O3 -march=native}" --libdir "$BUILD_DIR/pin_cg_libs" | tail -n 1)"
  printf '{"round": %d, "utc": "%s", "load": %s, "openpuma": %s, "generated": %s}\n' \
    "$r" "$(date -u +%FT%TZ)" "$load" "$puma_json" "$cg_json" >> "$OUT"
done
python3 "$HERE/compare_table.py" "$OUT" | tee "${OUT%.jsonl}.md"
