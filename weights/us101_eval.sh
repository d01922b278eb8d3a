#!/usr/bin/env bash
# The real-highway tables of weights/README.md (issue 32): the shipped highway model, the
# measurement-noise models of `bash weights/train.sh highway-noise` and the clean-data model with
# the central mode of `bash weights/train.sh highway-central` on the nine NGSIM US-101
# scenarios of crates/nest-data/data/commonroad/us101 (every scenario: --split all; every 5th
# step), with the learned hyperedges, none, and no neighbour at all, beside constant velocity;
# then the noise models on the held-out generated recording with noise, the central-mode model on
# the clean one.
# Writes runs/us101-eval/*.txt and *.json.
set -euo pipefail
cd "$(dirname "$0")/.."
export CANDLE_NUM_THREADS=1 MALLOC_MMAP_THRESHOLD_=33554432 MALLOC_TRIM_THRESHOLD_=4000000000 MALLOC_TOP_PAD_=268435456
X=${XTASK:-./target/release/xtask}
[[ -n ${XTASK:-} ]] || cargo build --release -p xtask
O=runs/us101-eval
US=crates/nest-data/data/commonroad/us101
mkdir -p $O
for m in shipped:weights/highway.safetensors noise:runs/highd-noise-F-seed0/best.safetensors \
  noise-smoothed:runs/highd-noise-smoothed-F-seed0/best.safetensors \
  central:runs/highd-central-F-seed0/best.safetensors; do
  name=${m%%:*}
  ckpt=${m#*:}
  [[ -f $ckpt ]] || { echo "skipping $name: no $ckpt"; continue; }
  $X eval --checkpoint "$ckpt" --dataset commonroad --path $US --split all --baselines cv \
    --json $O/$name.json > $O/$name.txt
  $X eval --checkpoint "$ckpt" --dataset commonroad --path $US --split all --baselines cv \
    --hypergraph empty --json $O/$name-empty.json > $O/$name-empty.txt
  $X eval --checkpoint "$ckpt" --dataset commonroad --path $US --split all --baselines cv \
    --target-only --json $O/$name-target-only.json > $O/$name-target-only.txt
  if [[ $name == noise* ]]; then
    $X eval --checkpoint "$ckpt" --dataset highd --path runs/highd-gen-noise --split test --baselines cv \
      --json $O/$name-generated.json > $O/$name-generated.txt
  elif [[ $name == central ]]; then
    # trained on the clean recordings: their held-out one, with and without hyperedges
    $X eval --checkpoint "$ckpt" --dataset highd --path runs/highd-gen --split test --baselines cv \
      --json $O/$name-generated.json > $O/$name-generated.txt
    $X eval --checkpoint "$ckpt" --dataset highd --path runs/highd-gen --split test --baselines cv \
      --hypergraph empty --json $O/$name-generated-empty.json > $O/$name-generated-empty.txt
  fi
done
for f in $O/*.txt; do
  echo "== $f"
  sed -n '/RMSE of the most probable mode/,/^samples\|^| samples/p' "$f" | grep '^|'
done
