#!/usr/bin/env bash
# Pinocchio + CppADCodeGen peer benchmark of the PUMA 560: Pinocchio tapes RNEA, CRBA, ABA and
# gravity for this one robot and compiles them into straight-line C, the fastest known anchor
# for the model's dynamics (see README.md here).
#
#   bash bench/peers/pinocchio-codegen/run.sh            # venv, build (about 6 min), 1 run
#   RUNS=3 BUILD=0 bash bench/peers/pinocchio-codegen/run.sh   # 3 more runs of the build
#
# Everything lands under build/ here (gitignored): the Python packages whose wheels carry
# Pinocchio's, Eigen's, CppAD's and CppADCodeGen's headers, the benchmark, the generated
# libraries, and one JSON line per run in build/pin_cg_results.jsonl.
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
BUILD_DIR="$HERE/build"
VENV="$BUILD_DIR/venv"
mkdir -p "$BUILD_DIR"
if [ ! -x "$VENV/bin/python" ]; then
  python3 -m venv "$VENV"
fi
# The versions the benchmark was written and checked against.
"$VENV/bin/pip" install --quiet --disable-pip-version-check \
  pin==4.1.0 cmeel-eigen==3.4.1 cmeel-cppad==20250000.2 cmeel-cppadcodegen==2.4.3 numpy
PYTHON="$VENV/bin/python" OUT="$BUILD_DIR" RUNS="${RUNS:-1}" BUILD="${BUILD:-1}" \
  bash "$HERE/build_pin_cg_bench.sh"
