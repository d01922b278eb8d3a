#!/usr/bin/env bash
# Reproduces the shipped checkpoints of weights/ (see weights/README.md for the tables).
# Usage: bash weights/train.sh [step...]   steps: clustering folds highway groups (default: the
# first three; `clustering` picks the C variant of the highway models, `groups` trains the
# highway seed study of issue 12 into runs/highd-groups-*, and copies nothing into weights/).
# Every run is seeded; on the same machine and thread count the numbers repeat exactly. The
# shipped weights were trained with RAYON_NUM_THREADS=1, the steps `folds` and `highway` in
# parallel (one core each) on a 2-core machine.
set -euo pipefail
cd "$(dirname "$0")/.."
export MALLOC_MMAP_THRESHOLD_=33554432 MALLOC_TRIM_THRESHOLD_=4000000000 MALLOC_TOP_PAD_=268435456
# XTASK: an already built xtask binary (default: build and use ./target/release/xtask).
X=${XTASK:-./target/release/xtask}
[[ -n ${XTASK:-} ]] || cargo build --release -p xtask
steps=("${@:-clustering folds highway}")
steps=(${steps[@]})

has() { for s in "${steps[@]}"; do [[ $s == "$1" ]] && return 0; done; return 1; }

# 1. The clustering variant of C, compared on the zara1 fold's validation split with a small budget.
if has clustering; then
  for c in prototypes anchored; do
    rm -rf runs/clustering-$c
    $X train --dataset eth_ucy --fold zara1 --clustering $c --epochs 2 --train-limit 4000 \
      --val-limit 2000 --seed 0 --out runs/clustering-$c
  done
fi
best_clustering() {
  python3 - <<'PY'
import json
best = {}
for c in ("prototypes", "anchored"):
    try:
        log = [json.loads(l) for l in open(f"runs/clustering-{c}/log.jsonl")]
        best[c] = min(r["val_min_ade"] for r in log)
    except OSError:
        pass
print(min(best, key=best.get) if best else "prototypes")
PY
}

# 2. The five ETH/UCY folds (leave-one-scene-out), best-of-20, with the settings of issue 12
#    (weights/eth_ucy-groups.json: centred-cosine C, bounded beta, residual vertex update,
#    target readout, kinematic decoder, relaxed WTA, size prior), 4 epochs over every training
#    sample.
if has folds; then
  for f in eth hotel univ zara1 zara2; do
    rm -rf runs/eth_ucy-$f
    $X train --dataset eth_ucy --fold $f --config weights/eth_ucy-groups.json --epochs 4 \
      --train-limit 0 --val-limit 1000 --seed 0 --out runs/eth_ucy-$f
    cp runs/eth_ucy-$f/best.safetensors weights/eth_ucy-$f.safetensors
  done
fi

# 3. Highway: generated highD-format recordings (5 x 300 s; split by recording: 3 train, 1 val,
#    1 test), full NEST and the ablations A-E with the same budget.
if has highway; then
  C=$(best_clustering)
  [[ -f runs/highd-gen/generator.json ]] || $X data generate-highd --out runs/highd-gen --recordings 5 --seed 7 --duration 300
  for ab in F A B C D E; do
    rm -rf runs/highd-$ab
    $X train --dataset highd --path runs/highd-gen --stride 5 --ablation $ab --clustering "$C" \
      --epochs 6 --train-limit 16000 --val-limit 500 --seed 0 --out runs/highd-$ab
  done
  cp runs/highd-F/best.safetensors weights/highway.safetensors
  for ab in A B C D E; do cp runs/highd-$ab/best.safetensors weights/highway-ablation-$ab.safetensors; done
fi

# 4. The highway settings of issue 12 (weights/highway-groups.json), not shipped: full NEST and
#    the ablations B and C at seeds 0, 1, 2 with the same budget (4 epochs x 12,000 windows),
#    for their spread over seeds (weights/README.md, "Highway with the settings of issue 12").
if has groups; then
  [[ -f runs/highd-gen/generator.json ]] || $X data generate-highd --out runs/highd-gen --recordings 5 --seed 7 --duration 300
  for s in 0 1 2; do
    for ab in F B C; do
      rm -rf runs/highd-groups-$ab-seed$s
      $X train --dataset highd --path runs/highd-gen --stride 5 --config weights/highway-groups.json \
        --ablation $ab --epochs 4 --train-limit 12000 --val-limit 500 --seed $s --out runs/highd-groups-$ab-seed$s
    done
  done
fi
