#!/usr/bin/env bash
# Reproduces the shipped checkpoints of weights/ (see weights/README.md for the tables).
# Usage: bash weights/train.sh [step...]   steps: clustering folds highway highway-de groups alone
# argoverse1 argoverse1-seeds argoverse1-choice argoverse1-study central highway-noise
# highway-central (default:
# folds highway groups; `clustering` is the model issue's comparison of the two C variants on
# zara1, whose winner then, prototypes, the anchored C of issue 12 has since replaced in both
# settings files; `groups` trains the seeds 1 and 2
# of the highway seed study of issue 12 into runs/highd-{F,B,C}-seed{1,2}, and copies nothing
# into weights/; `alone` trains the no-neighbour baselines of weights/README.md
# (`--target-only`): the five ETH/UCY folds into runs/eth_ucy-F-target and highway F at seeds
# 0-2 into runs/highd-F-target-seed{0,1,2}, and E at seed 0 into runs/highd-E-target-seed0;
# nothing is copied into weights/). `highway-de` and the highway runs of `alone` use
# weights/highway-target.json, the highway settings before the relative readout, with which
# their rows in weights/README.md were measured.
# Every run is seeded; on the same machine the numbers repeat exactly. The ETH/UCY folds are
# trained with the default sharded step (2 shards on rayon's threads with fused CPU kernels,
# one run at a time on the 2 cores; the shard count, not the thread count, fixes the result).
# The highway models are trained the same way (they were trained two runs at a time with
# RAYON_NUM_THREADS=1, which, by the same rule, gives the same files). Only the small clustering
# comparison of step 1 pins the reference step (one candle graph per batch), with which it was
# run: the sharded step computes the same gradient up to rounding but does not reproduce that
# run bit for bit (docs/design/speed.md, "Training speed").
set -euo pipefail
cd "$(dirname "$0")/.."
# The settings of .cargo/config.toml [env], which a binary started directly does not read:
# candle's element-wise pool off (the same numbers, about twice as fast) and glibc's heap kept.
export CANDLE_NUM_THREADS=1 MALLOC_MMAP_THRESHOLD_=33554432 MALLOC_TRIM_THRESHOLD_=4000000000 MALLOC_TOP_PAD_=268435456
# XTASK: an already built xtask binary (default: build and use ./target/release/xtask).
X=${XTASK:-./target/release/xtask}
[[ -n ${XTASK:-} ]] || cargo build --release -p xtask
steps=("${@:-folds highway groups}")
steps=(${steps[@]})

has() { for s in "${steps[@]}"; do [[ $s == "$1" ]] && return 0; done; return 1; }

# 1. The clustering variant of C, compared on the zara1 fold's validation split with a small budget.
if has clustering; then
  for c in prototypes anchored; do
    rm -rf runs/clustering-$c
    $X train --step reference --dataset eth_ucy --fold zara1 --clustering $c --epochs 2 --train-limit 4000 \
      --val-limit 2000 --seed 0 --out runs/clustering-$c
  done
fi

# 2. The five ETH/UCY folds (leave-one-scene-out), best-of-20, with the settings of issue 12
#    (weights/eth_ucy-groups.json: anchored C (GroupNet-like groups around the first s agents),
#    Pi_alpha with the scene's C statistics and each column's 4 largest values, beta in
#    [0.01, 0.05], residual vertex update, target readout, kinematic decoder, relaxed WTA with
#    epsilon 0.1, a size prior of 3 members per hyperedge), 8 epochs over every training
#    sample (chosen on the validation splits, docs/design/groups-that-form.md). The sharded step:
#    1.2 min (univ) to about 5 min per fold on the 2 cores.
#    zara1 alone takes weights/eth_ucy-zara1.json: the same settings with the anchored kernel's
#    sigma at 5 m instead of 10 m and the relative readout (readout: target_relative, the
#    highway model's), chosen on zara1's validation split in issue 12's tenth and eleventh
#    sessions (docs/design/anchor-sigma-and-per-fold-choices.md, "Tenth session", "Eleventh session"). zara1 was
#    trained then on an AMD EPYC (8-11 min); the four other folds are the Intel Xeon's
#    (weights/README.md).
fold_config() { if [[ -f weights/eth_ucy-$1.json ]]; then echo weights/eth_ucy-$1.json; else echo weights/eth_ucy-groups.json; fi; }
if has folds; then
  for f in eth hotel univ zara1 zara2; do
    rm -rf runs/eth_ucy-$f
    $X train --dataset eth_ucy --fold $f --config "$(fold_config $f)" --epochs 8 \
      --train-limit 0 --val-limit 1000 --seed 0 --out runs/eth_ucy-$f
    cp runs/eth_ucy-$f/best.safetensors weights/eth_ucy-$f.safetensors
  done
fi

# 3. Highway: generated highD-format recordings (5 x 300 s; split by recording: 3 train, 1 val,
#    1 test), full NEST and the ablations A-C with the settings of issue 12
#    (weights/highway-groups.json: those of the folds with K = 6, 16 -> 25 steps, epsilon 0.05,
#    the slope floor kappa 0.05 on alpha and the relative readout) and the same budget, 12
#    epochs over 16000 training windows, seed 0 (19-25 min per run with two runs at a time on
#    the 2 cores, as they were trained). The step `highway-de` trains the ablations D and E the
#    same way with weights/highway-target.json; they are not shipped (their seed-0 rows are in
#    weights/README.md).
highway_runs() {
  local config=$1
  shift
  [[ -f runs/highd-gen/generator.json ]] || $X data generate-highd --out runs/highd-gen --recordings 5 --seed 7 --duration 300
  for ab in "$@"; do
    rm -rf runs/highd-$ab-seed0
    $X train --dataset highd --path runs/highd-gen --stride 5 --config "$config" \
      --ablation $ab --epochs 12 --train-limit 16000 --val-limit 500 --seed 0 --out runs/highd-$ab-seed0
  done
}
if has highway; then
  highway_runs weights/highway-groups.json F A B C
  cp runs/highd-F-seed0/best.safetensors weights/highway.safetensors
  for ab in A B C; do cp runs/highd-$ab-seed0/best.safetensors weights/highway-ablation-$ab.safetensors; done
fi
if has highway-de; then
  highway_runs weights/highway-target.json D E
fi

# 4. The seed study of issue 12: F and the ablations B and C at seeds 1 and 2 with the budget of
#    step 3 (seed 0 is step 3's runs), for their spread over seeds (weights/README.md).
if has groups; then
  [[ -f runs/highd-gen/generator.json ]] || $X data generate-highd --out runs/highd-gen --recordings 5 --seed 7 --duration 300
  for s in 1 2; do
    for ab in F B C; do
      rm -rf runs/highd-$ab-seed$s
      $X train --dataset highd --path runs/highd-gen --stride 5 --config weights/highway-groups.json \
        --ablation $ab --epochs 12 --train-limit 16000 --val-limit 500 --seed $s --out runs/highd-$ab-seed$s
    done
  done
fi

# 5. The no-neighbour baselines: the same models trained (and evaluated, `eval --target-only`)
#    on the targets alone, with the budgets of steps 2 and 3 (about 2-4 min per run).
if has alone; then
  for f in eth hotel univ zara1 zara2; do
    rm -rf runs/eth_ucy-$f-target
    $X train --dataset eth_ucy --fold $f --config "$(fold_config $f)" --epochs 8 \
      --train-limit 0 --val-limit 1000 --seed 0 --target-only --out runs/eth_ucy-$f-target
  done
  [[ -f runs/highd-gen/generator.json ]] || $X data generate-highd --out runs/highd-gen --recordings 5 --seed 7 --duration 300
  for s in 0 1 2; do
    rm -rf runs/highd-F-target-seed$s
    $X train --dataset highd --path runs/highd-gen --stride 5 --config weights/highway-target.json \
      --ablation F --epochs 12 --train-limit 16000 --val-limit 500 --seed $s --target-only --out runs/highd-F-target-seed$s
  done
  # The single-mode ablation E on the targets alone (seed 0), against step 3's highway-de E.
  rm -rf runs/highd-E-target-seed0
  $X train --dataset highd --path runs/highd-gen --stride 5 --config weights/highway-target.json \
    --ablation E --epochs 12 --train-limit 16000 --val-limit 500 --seed 0 --target-only --out runs/highd-E-target-seed0
fi

# 6. Argoverse 1 (real vehicles, map-free): the 3,900 public sequences (ARGOVERSE1 names their
#    folder; where to get them: crates/nest-data/data/argoverse1/README.md), the fixed split by
#    sequence number, the AGENT plus every moving fully tracked vehicle as training targets
#    (--extra-targets: 11,973 training samples). The shipped model (step `argoverse1`):
#    weights/argoverse1.json, the highway settings with 20 -> 30 steps and issue 32's loss (the
#    central mode, weight 1, and the distance target softmax(-ADE / 1 m)), 36 epochs with the
#    random rotation of +-15 degrees, seed 0, chosen on the validation part against the same
#    budget without that loss (step `argoverse1-choice`, weights/argoverse1-study.json: val
#    minADE_6 / minFDE_6 1.389 / 2.740 against 1.510 / 2.872) and the 12-epoch model shipped
#    before (1.728 / 3.282); 51 min beside the other 36-epoch run on the 2 cores (one rayon
#    thread each; the shard count fixes the result). The step also trains
#    the baseline of the same settings and budget on the targets alone, seeds 0-2 (8-9 min each).
#    `argoverse1-study` trains the seed study of weights/README.md, one budget for all (8
#    epochs, no rotation, weights/argoverse1-study.json): full NEST (F), the ablations B (no small
#    world) and C (pairwise graph) and the model trained on the targets alone, seeds 0-2, into
#    runs/argoverse1-{F,B,C,target}-seed{0,1,2} (3-12 min each).
argoverse1_run() {
  local out=$1 seed=$2 epochs=$3 cfg=$4
  shift 4
  rm -rf runs/$out
  $X train --dataset argoverse1 --path "${ARGOVERSE1:?set ARGOVERSE1 to the folder of the Argoverse 1 sequences}" \
    --extra-targets --config $cfg --epochs $epochs --train-limit 0 --val-limit 0 \
    --seed $seed "$@" --out runs/$out
}
if has argoverse1; then
  argoverse1_run argoverse1-central 0 36 weights/argoverse1.json --rotation-deg 15 --ablation F
  cp runs/argoverse1-central/best.safetensors weights/argoverse1.safetensors
  # The baseline of the same settings and budget trained on the targets alone, seeds 0-2 (not
  # shipped).
  for s in 0 1 2; do
    argoverse1_run argoverse1-central-target-seed$s $s 36 weights/argoverse1.json --rotation-deg 15 \
      --ablation F --target-only
  done
fi
# Full NEST at the shipped settings and budget with seed 1, for its spread (not shipped; 36 min
# with 2 threads on the 2 cores, beside a CI run for half of it; seed 2 was not trained).
if has argoverse1-seeds; then
  argoverse1_run argoverse1-central-seed1 1 36 weights/argoverse1.json --rotation-deg 15 --ablation F
fi
# The comparison it was chosen against (not shipped): the same budget with argoverse1-study.json.
if has argoverse1-choice; then
  argoverse1_run argoverse1-long 0 36 weights/argoverse1-study.json --rotation-deg 15 --ablation F
fi
if has argoverse1-study; then
  for s in 0 1 2; do
    argoverse1_run argoverse1-F-seed$s $s 8 weights/argoverse1-study.json --ablation F
    argoverse1_run argoverse1-target-seed$s $s 8 weights/argoverse1-study.json --ablation F --target-only
    argoverse1_run argoverse1-B-seed$s $s 8 weights/argoverse1-study.json --ablation B
    argoverse1_run argoverse1-C-seed$s $s 8 weights/argoverse1-study.json --ablation C
  done
fi

# 7. Issue 32, the most probable mode: the five ETH/UCY folds with the central mode (generator 0's
#    NLL on every sample, weight 3; half of the mode probabilities' target on it,
#    central_mode_mass 0.5, so that it is the most probable mode) and the distance target of the
#    mode probabilities (softmax(-ADE / 0.5 m)), chosen on the validation splits against the
#    central mode alone, the distance target alone, weights 0.3 and 1 and weight 3 without the
#    mass (weights/README.md, "The most probable mode"); otherwise the settings and budget of
#    step 2 (weights/eth_ucy-central.json, zara1 weights/eth_ucy-central-zara1.json). 2-9 min per
#    fold on the 2 cores. Shipped beside the folds of step 2, which stay the default.
if has central; then
  for f in eth hotel univ zara1 zara2; do
    cfg=weights/eth_ucy-central.json
    [[ $f == zara1 ]] && cfg=weights/eth_ucy-central-zara1.json
    rm -rf runs/eth_ucy-central-$f
    $X train --dataset eth_ucy --fold $f --config $cfg --epochs 8 \
      --train-limit 0 --val-limit 1000 --seed 0 --out runs/eth_ucy-central-$f
    cp runs/eth_ucy-central-$f/best.safetensors weights/eth_ucy-central-$f.safetensors
  done
fi

# 8. Issue 32, a highway model for real tracks (not shipped: it is worse than constant velocity
#    on the US-101 scenarios, weights/README.md): generated recordings with tracker-like
#    measurement noise on the positions (sigma 0.05 m, correlation 0.5 s; the same traffic as
#    runs/highd-gen), full NEST with the central mode and the distance target, trained on
#    differenced kinematics (weights/highway-noise.json) and on the causal quadratic's
#    (weights/highway-noise-smoothed.json), the budget of step 3 (17-22 min each).
if has highway-noise; then
  [[ -f runs/highd-gen-noise/generator.json ]] || $X data generate-highd --out runs/highd-gen-noise \
    --recordings 5 --seed 7 --duration 300 --position-noise 0.05 --noise-correlation 0.5
  for v in noise noise-smoothed; do
    rm -rf runs/highd-$v-F-seed0
    $X train --dataset highd --path runs/highd-gen-noise --stride 5 --config weights/highway-$v.json \
      --ablation F --epochs 12 --train-limit 16000 --val-limit 500 --seed 0 --out runs/highd-$v-F-seed0
  done
fi

# 9. Issue 32, the mode loss on the highway model (not shipped: beyond 3 s it is still worse than
#    constant velocity on the US-101 scenarios, weights/README.md): the clean recordings of
#    runs/highd-gen, weights/highway-central.json (the shipped highway settings with the central
#    mode, weight 1, half of the probabilities' target on it, and the distance target
#    softmax(-ADE / 1 m)), the budget of step 3 (16 min on the 2 cores).
if has highway-central; then
  [[ -f runs/highd-gen/generator.json ]] || $X data generate-highd --out runs/highd-gen --recordings 5 --seed 7 --duration 300
  rm -rf runs/highd-central-F-seed0
  $X train --dataset highd --path runs/highd-gen --stride 5 --config weights/highway-central.json \
    --ablation F --epochs 12 --train-limit 16000 --val-limit 500 --seed 0 --out runs/highd-central-F-seed0
fi
