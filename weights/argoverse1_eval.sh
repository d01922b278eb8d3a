#!/usr/bin/env bash
# The Argoverse 1 tables of weights/README.md: every evaluation on the test part of the fixed
# split (read here only), then the tables printed by weights/argoverse1_tables.py.
# Usage: ARGOVERSE1=/path/to/the/sequences bash weights/argoverse1_eval.sh
# Needs the runs of `bash weights/train.sh argoverse1 argoverse1-study` in runs/ (the target-only
# baseline and the seed study)
# and weights/argoverse1.safetensors. Writes runs/argoverse1-eval/*.json and *.txt.
set -euo pipefail
cd "$(dirname "$0")/.."
export CANDLE_NUM_THREADS=1 MALLOC_MMAP_THRESHOLD_=33554432 MALLOC_TRIM_THRESHOLD_=4000000000 MALLOC_TOP_PAD_=268435456
X=${XTASK:-./target/release/xtask}
[[ -n ${XTASK:-} ]] || cargo build --release -p xtask
D=${ARGOVERSE1:?set ARGOVERSE1 to the folder of the Argoverse 1 sequences}
O=runs/argoverse1-eval
S=weights/argoverse1.safetensors
mkdir -p $O
ev() { # name, then eval arguments
  local name=$1
  shift
  $X eval --path "$D" --split test --metrics argoverse1 --json $O/$name.json "$@" > $O/$name.txt
}
# 1. The shipped model beside constant velocity, cv-multi and the nearest-neighbour baseline
#    (over the same training trajectories as the model: the AGENTs and the extra targets).
ev main --checkpoint $S --extra-targets --baselines cv,cv-multi,nn
#    Full NEST at seed 1 (train.sh step argoverse1-seeds), and the same settings and budget
#    trained on the targets alone, seeds 0-2 (train.sh step argoverse1).
ev central-seed1 --checkpoint runs/argoverse1-central-seed1/best.safetensors --baselines cv
for s in 0 1 2; do
  ev target-trained-seed$s --checkpoint runs/argoverse1-central-target-seed$s/best.safetensors \
    --baselines cv --target-only
done
# 2. The interaction of the shipped model: no hyperedges; the degree-preserving rewiring over
#    5 draws (seeds 0-4); no neighbour at all.
ev empty --checkpoint $S --baselines cv --hypergraph empty
ev degree-preserving --checkpoint $S --baselines cv --hypergraph degree-preserving --draws 5
ev target-only-input --checkpoint $S --baselines cv --target-only
# 3. The seed study (same budget): F, B, C and the model trained on the targets alone.
for s in 0 1 2; do
  for ab in F B C; do
    ev study-$ab-seed$s --checkpoint runs/argoverse1-$ab-seed$s/best.safetensors --baselines cv
  done
  ev study-target-seed$s --checkpoint runs/argoverse1-target-seed$s/best.safetensors --baselines cv --target-only
done
# 4. The groups and the modes (every test sample), limits at every step and every 0.5 s.
$X diagnose --checkpoint $S --path "$D" --split test --json $O/diagnose.json > $O/diagnose.txt
$X diagnose --checkpoint $S --path "$D" --split test --limit-interval 0.5 --json $O/diagnose-0.5s.json > $O/diagnose-0.5s.txt
# 5. Transfer: the shipped model on every bundled Argoverse 2 scenario, 20 -> 30 steps.
$X eval --checkpoint $S --dataset av2 --every-scenario --model-window --split test --metrics argoverse1 \
  --baselines cv,cv-multi --json $O/av2.json > $O/av2.txt
python3 weights/argoverse1_tables.py $O
