#!/usr/bin/env bash
# The ETH/UCY tables of README.md and weights/README.md (issue 32): every shipped fold on its
# test split at k = 1, 5 and 20 beside constant velocity, with its predictions (for the mode
# probabilities), then the tables printed by weights/eth_ucy_tables.py.
# Usage: bash weights/eth_ucy_eval.sh [PREFIX] [OUT_DIR]
#   evaluates weights/PREFIX-<fold>.safetensors (defaults: eth_ucy, the default folds, into
#   runs/eth_ucy-eval-before; the central-mode folds of issue 32: eth_ucy-central into
#   runs/eth_ucy-eval)
set -euo pipefail
cd "$(dirname "$0")/.."
export CANDLE_NUM_THREADS=1 MALLOC_MMAP_THRESHOLD_=33554432 MALLOC_TRIM_THRESHOLD_=4000000000 MALLOC_TOP_PAD_=268435456
X=${XTASK:-./target/release/xtask}
[[ -n ${XTASK:-} ]] || cargo build --release -p xtask
P=${1:-eth_ucy}
O=${2:-runs/eth_ucy-eval-before}
mkdir -p "$O"
for f in eth hotel univ zara1 zara2; do
  $X eval --checkpoint "weights/$P-$f.safetensors" --baselines cv --json "$O/$f.json" \
    --predictions "$O/$f.jsonl" > "$O/$f.txt"
done
python3 weights/eth_ucy_tables.py "$O"
if [[ $P != eth_ucy && -d runs/eth_ucy-eval-before ]]; then
  python3 weights/eth_ucy_tables.py "$O" runs/eth_ucy-eval-before
fi
