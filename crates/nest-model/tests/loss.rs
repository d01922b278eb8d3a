//! `NestLoss`: winner selection, Laplace NLL (hard, relaxed and balanced WTA) and cross-entropy against hand computations,
//! masked steps and sample without future ignored, gradients only through the winner.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use candle_core::{Device, Tensor, Var};
use nest_model::{NestLoss, Prediction, capped_assignment};
use proptest::prelude::*;

fn scalar(t: &Tensor) -> f64 {
    t.to_scalar::<f32>().unwrap() as f64
}

/// B = 1, K = 2, T = 2. Future (1, 0), (2, 0). Mode 0 sits at the origin; mode 1 is at
/// (1, 0.5), (2, 0) with scales (0.5, 1), (2, 0.25).
fn case(loc1_step1: [f32; 2]) -> (Prediction, Tensor) {
    let dev = Device::Cpu;
    let loc = Tensor::new(&[[[[0f32, 0.], [0., 0.]], [[1., 0.5], loc1_step1]]], &dev).unwrap();
    let scale = Tensor::new(&[[[[1f32, 1.], [1., 1.]], [[0.5, 1.], [2., 0.25]]]], &dev).unwrap();
    let logits = Tensor::new(&[[0.3f32, -0.2]], &dev).unwrap();
    let probs = candle_nn::ops::softmax_last_dim(&logits).unwrap();
    let future = Tensor::new(&[[[1f32, 0.], [2., 0.]]], &dev).unwrap();
    (
        Prediction {
            loc,
            scale,
            logits,
            probs,
        },
        future,
    )
}

fn ce_of_mode_1() -> f64 {
    // −log softmax([0.3, −0.2])_1 = ln(e^0.3 + e^−0.2) + 0.2
    (0.3f64.exp() + (-0.2f64).exp()).ln() + 0.2
}

#[test]
fn nll_and_ce_match_the_hand_computation() {
    let (p, future) = case([2., 0.]);
    let mask = Tensor::new(&[[1f32, 1.]], &Device::Cpu).unwrap();
    let parts = NestLoss::default().forward(&p, &future, &mask).unwrap();
    assert_eq!(parts.winner.to_vec1::<u32>().unwrap(), vec![1]);
    // ADE: mode 0 (1 + 2) / 2 = 1.5; mode 1 (0.5 + 0) / 2 = 0.25.
    assert!((parts.min_ade.to_vec1::<f32>().unwrap()[0] - 0.25).abs() < 1e-6);
    // step 0: ln(2·0.5) + 0/0.5 + ln(2·1) + 0.5/1 = ln 2 + 0.5
    // step 1: ln(2·2) + 0/2 + ln(2·0.25) + 0/0.25 = ln 2
    let nll = (2.0f64.ln() + 0.5 + 2.0f64.ln()) / 2.0;
    assert!(
        (scalar(&parts.nll) - nll).abs() < 1e-6,
        "{}",
        scalar(&parts.nll)
    );
    assert!((scalar(&parts.ce) - ce_of_mode_1()).abs() < 1e-6);
    assert!((scalar(&parts.total) - nll - ce_of_mode_1()).abs() < 1e-6);
    let weighted = NestLoss {
        ce_weight: 0.5,
        ..NestLoss::default()
    }
    .forward(&p, &future, &mask)
    .unwrap();
    assert!((scalar(&weighted.total) - nll - 0.5 * ce_of_mode_1()).abs() < 1e-6);
}

#[test]
fn a_masked_step_changes_nothing() {
    let (p, future) = case([2., 0.]);
    let mask = Tensor::new(&[[1f32, 0.]], &Device::Cpu).unwrap();
    let parts = NestLoss::default().forward(&p, &future, &mask).unwrap();
    // Only step 0 counts: winner mode 1 (ADE 0.5 vs 1), NLL = ln 2 + 0.5.
    assert_eq!(parts.winner.to_vec1::<u32>().unwrap(), vec![1]);
    assert!((scalar(&parts.nll) - (2.0f64.ln() + 0.5)).abs() < 1e-6);
    // Moving the prediction and the ground truth at the masked step (even to NaN) changes
    // nothing, although far from the truth it would make mode 0 the winner.
    let (p2, _) = case([-50., 80.]);
    for value in [100f32, f32::NAN] {
        let future2 = Tensor::new(&[[[1f32, 0.], [value, -value]]], &Device::Cpu).unwrap();
        let other = NestLoss::default().forward(&p2, &future2, &mask).unwrap();
        assert_eq!(scalar(&other.total), scalar(&parts.total));
        assert_eq!(other.winner.to_vec1::<u32>().unwrap(), vec![1]);
    }
    // Unmasked, the same change does matter.
    let full = Tensor::new(&[[1f32, 1.]], &Device::Cpu).unwrap();
    let moved = NestLoss::default().forward(&p2, &future, &full).unwrap();
    assert_eq!(moved.winner.to_vec1::<u32>().unwrap(), vec![0]);
}

/// `t` with a second sample, `second(t)`, stacked after it along the batch axis.
fn stack2(t: &Tensor, second: impl Fn(&Tensor) -> Tensor) -> Tensor {
    Tensor::cat(&[t, &second(t)], 0).unwrap()
}

/// Every tensor of `p` with a second sample stacked after it ([`stack2`]).
fn stack2_prediction(p: &Prediction, second: impl Fn(&Tensor) -> Tensor) -> Prediction {
    Prediction {
        loc: stack2(&p.loc, &second),
        scale: stack2(&p.scale, &second),
        logits: stack2(&p.logits, &second),
        probs: stack2(&p.probs, &second),
    }
}

#[test]
fn a_sample_without_future_is_left_out_of_the_mean() {
    let (p, future) = case([2., 0.]);
    let triple = |a: &Tensor| (a * 3.0).unwrap();
    let p2 = stack2_prediction(&p, triple);
    let future2 = stack2(&future, triple);
    let mask = Tensor::new(&[[1f32, 1.], [0., 0.]], &Device::Cpu).unwrap();
    let one = NestLoss::default()
        .forward(
            &p,
            &future,
            &Tensor::new(&[[1f32, 1.]], &Device::Cpu).unwrap(),
        )
        .unwrap();
    let two = NestLoss::default().forward(&p2, &future2, &mask).unwrap();
    assert!((scalar(&one.total) - scalar(&two.total)).abs() < 1e-6);
    assert!(scalar(&two.total).is_finite());
}

#[test]
fn only_the_winner_gets_location_gradients() {
    let (p, future) = case([2., 0.]);
    let loc = Var::from_tensor(&p.loc).unwrap();
    let logits = Var::from_tensor(&p.logits).unwrap();
    let pred = Prediction {
        loc: loc.as_tensor().clone(),
        scale: p.scale.clone(),
        probs: candle_nn::ops::softmax_last_dim(logits.as_tensor()).unwrap(),
        logits: logits.as_tensor().clone(),
    };
    let mask = Tensor::new(&[[1f32, 1.]], &Device::Cpu).unwrap();
    let parts = NestLoss::default().forward(&pred, &future, &mask).unwrap();
    let grads = parts.total.backward().unwrap();
    let g = grads.get(loc.as_tensor()).unwrap();
    let g0 = g.narrow(1, 0, 1).unwrap().abs().unwrap().sum_all().unwrap();
    let g1 = g.narrow(1, 1, 1).unwrap().abs().unwrap().sum_all().unwrap();
    assert_eq!(scalar(&g0), 0.0);
    assert!(scalar(&g1) > 0.0);
    // d CE / d logits = softmax − one_hot(winner).
    let gl = grads
        .get(logits.as_tensor())
        .unwrap()
        .to_vec2::<f32>()
        .unwrap();
    let p1 = (-0.2f64).exp() / (0.3f64.exp() + (-0.2f64).exp());
    assert!((gl[0][0] as f64 - (1.0 - p1)).abs() < 1e-6);
    assert!((gl[0][1] as f64 - (p1 - 1.0)).abs() < 1e-6);
}

fn close_to(a: f64, b: f64, tol: f64) {
    assert!((a - b).abs() < tol, "{a} != {b}");
}

fn flat(t: &Tensor) -> Vec<f32> {
    t.flatten_all().unwrap().to_vec1().unwrap()
}

#[test]
fn relaxed_wta_weights_the_losers_by_epsilon_over_k_minus_1() {
    let (p, future) = case([2., 0.]);
    let mask = Tensor::new(&[[1f32, 1.]], &Device::Cpu).unwrap();
    let ln2 = 2f64.ln();
    // Winner (mode 1): ((ln 1 + 0 + ln 2 + 0.5) + (ln 4 + 0 + ln 0.5 + 0)) / 2 = ln 2 + 0.25.
    let nll_1 = ln2 + 0.25;
    // Mode 0: ((ln 2 + 1 + ln 2 + 0) + (ln 2 + 2 + ln 2 + 0)) / 2 = 2 ln 2 + 1.5.
    let nll_0 = 2.0 * ln2 + 1.5;
    let hard = NestLoss::default().forward(&p, &future, &mask).unwrap();
    close_to(scalar(&hard.nll), nll_1, 1e-6);
    let eps = 0.2;
    let relaxed = NestLoss {
        wta_epsilon: eps,
        ..NestLoss::default()
    }
    .forward(&p, &future, &mask)
    .unwrap();
    close_to(
        scalar(&relaxed.nll),
        (1.0 - eps) * nll_1 + eps * nll_0,
        1e-6,
    );
    // The winner, min ADE and cross-entropy do not change.
    assert_eq!(relaxed.winner.to_vec1::<u32>().unwrap(), vec![1]);
    close_to(scalar(&relaxed.ce), scalar(&hard.ce), 1e-7);
    close_to(
        scalar(&relaxed.total),
        scalar(&relaxed.nll) + scalar(&relaxed.ce),
        1e-6,
    );
    // The losing mode now gets a gradient.
    let loc = candle_core::Var::from_tensor(&p.loc).unwrap();
    let p2 = Prediction {
        loc: loc.as_tensor().clone(),
        ..p
    };
    let parts = NestLoss {
        wta_epsilon: eps,
        ..NestLoss::default()
    }
    .forward(&p2, &future, &mask)
    .unwrap();
    let g = parts.total.backward().unwrap();
    let grad = flat(g.get(&loc).unwrap());
    assert!(grad[..4].iter().any(|&x| x != 0.0), "{grad:?}");
}

/// Hand-worked assignments: the pairs go in increasing ADE, each sample takes the first mode
/// with room.
#[test]
fn capped_assignment_matches_hand_worked_cases() {
    // n = 3, K = 2, c = 1: cap ⌈1.5⌉ = 2. Every sample prefers mode 0; pairs in order
    // (0.1, s0, m0) → s0; (0.2, s1, m0) → s1, mode 0 full; (0.3, s2, m0) no room;
    // (0.4, s2, m1) → s2.
    let ade = vec![vec![0.1f32, 0.5], vec![0.2, 0.9], vec![0.3, 0.4]];
    assert_eq!(capped_assignment(&ade, &[true; 3], 1.0), vec![0, 0, 1]);
    // c = 2: cap ⌈3⌉ = 3, nothing binds: each sample's own best.
    assert_eq!(capped_assignment(&ade, &[true; 3], 2.0), vec![0, 0, 0]);
    // n = 2, cap 1: the sample closer to mode 0 keeps it, even the one listed second.
    let ade = vec![vec![0.5f32, 0.6], vec![0.1, 0.9]];
    assert_eq!(capped_assignment(&ade, &[true; 2], 1.0), vec![1, 0]);
    // A sample without a future takes its best mode and no room; equal ADEs go to the
    // lower sample index (s1 before s2 at 0.1).
    let ade = vec![vec![0.0f32, 1.0], vec![0.1, 0.2], vec![0.1, 0.3]];
    assert_eq!(
        capped_assignment(&ade, &[false, true, true], 1.0),
        vec![0, 0, 1]
    );
    // c below 1 acts as 1 (every sample still gets a mode with room).
    let ade = vec![vec![0.1f32, 0.5], vec![0.2, 0.9], vec![0.3, 0.4]];
    assert_eq!(capped_assignment(&ade, &[true; 3], 0.1), vec![0, 0, 1]);
}

proptest! {
    /// Invariants of the capped assignment: no mode holds more than ⌈c n / K⌉ valid samples; a
    /// valid sample that does not get its own best mode finds every mode closer to it full; a
    /// sample without a future keeps its own best; with c ≥ K nothing binds.
    #[test]
    fn capped_assignment_respects_the_capacity_and_only_moves_samples_off_full_modes(
        k in 1usize..6,
        rows in prop::collection::vec((prop::collection::vec(0f32..10.0, 6), any::<bool>()), 1..24),
        c in 1.0f64..4.0,
    ) {
        let ade: Vec<Vec<f32>> = rows.iter().map(|(r, _)| r[..k].to_vec()).collect();
        let valid: Vec<bool> = rows.iter().map(|(_, v)| *v).collect();
        let own = |row: &[f32]| {
            let mut a = 0;
            for (m, v) in row.iter().enumerate() {
                if *v < row[a] { a = m; }
            }
            a as u32
        };
        let picks = capped_assignment(&ade, &valid, c);
        prop_assert_eq!(picks.len(), ade.len());
        let n = valid.iter().filter(|v| **v).count();
        let cap = ((c * n as f64 / k as f64).ceil() as usize).max(1);
        let mut load = vec![0usize; k];
        for (p, v) in picks.iter().zip(&valid) {
            prop_assert!((*p as usize) < k);
            if *v { load[*p as usize] += 1; }
        }
        prop_assert!(load.iter().all(|&l| l <= cap), "load {:?} cap {}", load, cap);
        for (b, row) in ade.iter().enumerate() {
            let p = picks[b] as usize;
            if !valid[b] {
                prop_assert_eq!(picks[b], own(row));
                continue;
            }
            for (m, v) in row.iter().enumerate() {
                if *v < row[p] {
                    prop_assert_eq!(load[m], cap, "sample {} left mode {} with room", b, m);
                }
            }
        }
        let free = capped_assignment(&ade, &valid, k as f64);
        let own_all: Vec<u32> = ade.iter().map(|r| own(r)).collect();
        prop_assert_eq!(free, own_all);
    }
}

/// Two identical samples of [`case`] both closest to mode 1, `K = 2`, `c = 1`: cap ⌈1·2/2⌉ = 1,
/// so the first keeps mode 1 (equal ADE, lower index) and the second trains mode 0; the
/// cross-entropy still targets mode 1 for both.
#[test]
fn balanced_wta_trains_the_next_mode_when_the_best_is_full() {
    let (p, future) = case([2., 0.]);
    let same = |t: &Tensor| t.clone();
    let two = stack2_prediction(&p, same);
    let future = stack2(&future, same);
    let mask = Tensor::new(&[[1f32, 1.], [1., 1.]], &Device::Cpu).unwrap();
    let ln2 = 2f64.ln();
    let (nll_1, nll_0) = (ln2 + 0.25, 2.0 * ln2 + 1.5);
    let parts = NestLoss {
        wta_capacity: Some(1.0),
        ..NestLoss::default()
    }
    .forward(&two, &future, &mask)
    .unwrap();
    assert_eq!(parts.winner.to_vec1::<u32>().unwrap(), vec![1, 1]);
    assert_eq!(parts.assigned.to_vec1::<u32>().unwrap(), vec![1, 0]);
    close_to(scalar(&parts.nll), (nll_1 + nll_0) / 2.0, 1e-6);
    close_to(scalar(&parts.ce), ce_of_mode_1(), 1e-6);
    // min ADE stays each sample's own best (0.25).
    assert_eq!(parts.min_ade.to_vec1::<f32>().unwrap(), vec![0.25, 0.25]);
    // With the relaxed weights ε on top, the assigned mode has 1 − ε.
    let eps = 0.2;
    let both = NestLoss {
        wta_capacity: Some(1.0),
        wta_epsilon: eps,
        ..NestLoss::default()
    }
    .forward(&two, &future, &mask)
    .unwrap();
    let first = (1.0 - eps) * nll_1 + eps * nll_0;
    let second = (1.0 - eps) * nll_0 + eps * nll_1;
    close_to(scalar(&both.nll), (first + second) / 2.0, 1e-6);
    // c = 2 gives room for both: the plain loss.
    let plain = NestLoss::default().forward(&two, &future, &mask).unwrap();
    let roomy = NestLoss {
        wta_capacity: Some(2.0),
        ..NestLoss::default()
    }
    .forward(&two, &future, &mask)
    .unwrap();
    assert_eq!(roomy.assigned.to_vec1::<u32>().unwrap(), vec![1, 1]);
    close_to(scalar(&roomy.nll), scalar(&plain.nll), 1e-7);
    close_to(scalar(&plain.nll), nll_1, 1e-6);
}

/// `L_cf = (1/S) Σ_b w_b max(0, NLL_b(E) − NLL_b(Ẽ) + m)`, worked by hand: B = 3, m = 0.1,
/// S = 3; sample 0 is active (1.0 − 0.8 + 0.1 = 0.3), sample 1 is past the margin
/// (0.5 − 0.9 + 0.1 < 0), sample 2 does not count (w = 0, e.g. a single agent).
#[test]
fn counterfactual_hinge_matches_the_hand_computation() {
    let dev = Device::Cpu;
    let learned = Var::from_vec(vec![1.0f32, 0.5, 2.0], 3, &dev).unwrap();
    let random = Var::from_vec(vec![0.8f32, 0.9, 1.0], 3, &dev).unwrap();
    let counts = Tensor::new(&[1f32, 1., 0.], &dev).unwrap();
    let l = nest_model::counterfactual_hinge(&learned, &random, &counts, 0.1, 3.0).unwrap();
    close_to(scalar(&l), 0.3 / 3.0, 1e-6);
    // Gradient: +1/S on the active sample's learned NLL, −1/S on its random one, 0 elsewhere.
    let grads = l.backward().unwrap();
    let gl = flat(grads.get(&learned).unwrap());
    let gr = flat(grads.get(&random).unwrap());
    for (g, want) in gl.iter().zip([1.0 / 3.0, 0.0, 0.0]) {
        close_to(f64::from(*g), want, 1e-6);
    }
    for (g, want) in gr.iter().zip([-1.0 / 3.0, 0.0, 0.0]) {
        close_to(f64::from(*g), want, 1e-6);
    }
    // A shard's share: the same sum over the whole batch's S = 6.
    let half = nest_model::counterfactual_hinge(&learned, &random, &counts, 0.1, 6.0).unwrap();
    close_to(scalar(&half), 0.3 / 6.0, 1e-6);
    // m = 0 and equal NLLs: nothing to learn.
    let zero = nest_model::counterfactual_hinge(&learned, &learned, &counts, 0.0, 3.0).unwrap();
    assert_eq!(scalar(&zero), 0.0);
    // Shapes must agree.
    let short = Tensor::new(&[1f32, 1.], &dev).unwrap();
    assert!(nest_model::counterfactual_hinge(&learned, &random, &short, 0.1, 3.0).is_err());
}

#[test]
fn nll_sample_is_the_unreduced_nll() {
    let (p, future) = case([2., 0.]);
    let mask = Tensor::new(&[[1f32, 1.]], &Device::Cpu).unwrap();
    let parts = NestLoss::default().forward(&p, &future, &mask).unwrap();
    let nll = (2.0f64.ln() + 0.5 + 2.0f64.ln()) / 2.0;
    close_to(f64::from(flat(&parts.nll_sample)[0]), nll, 1e-6);
    // Without any valid step the sample's NLL is 0, as it is left out of the mean.
    let none = Tensor::new(&[[0f32, 0.]], &Device::Cpu).unwrap();
    let parts = NestLoss::default().forward(&p, &future, &none).unwrap();
    assert_eq!(flat(&parts.nll_sample), vec![0.0]);
}

/// `overlap_prior`, worked by hand: sample 0 has three agents with memberships (1, 1, 0),
/// (1, 1, 1), (0, 0, 1) in three hyperedges; pairs (0, 1) share agents 0 and 1 (2/3), (0, 2)
/// and (1, 2) agent 1 (1/3 each): mean 4/9. Sample 1 has one valid agent and counts for nothing
/// (its padded rows hold garbage memberships). With a soft membership 0.5 the shared fraction
/// is the product.
#[test]
fn overlap_prior_matches_the_hand_computation() {
    let dev = Device::Cpu;
    let membership = Tensor::new(
        &[
            [[1f32, 1., 0.], [1., 1., 1.], [0., 0., 1.]],
            [[1., 1., 1.], [1., 1., 1.], [1., 1., 1.]],
        ],
        &dev,
    )
    .unwrap();
    let valid = Tensor::new(&[[1f32, 1., 1.], [1., 0., 0.]], &dev).unwrap();
    let o = nest_model::overlap_prior(&membership, &valid, None).unwrap();
    close_to(scalar(&o), 4.0 / 9.0, 1e-6);
    // A shard's share of a batch whose (sample, hyperedge) cells are twice these: half.
    let norm = nest_model::LossNorm {
        samples: 2.0,
        cells: 6.0,
        agents: 6.0,
    };
    let half = nest_model::overlap_prior(&membership, &valid, Some(&norm)).unwrap();
    close_to(scalar(&half), 2.0 / 9.0, 1e-6);
    // Soft: agent 0 at (0.5, 0.5, 0) shares 0.25 between hyperedges 0 and 1.
    let soft = Tensor::new(&[[[0.5f32, 0.5, 0.], [0., 0., 1.]]], &dev).unwrap();
    let v2 = Tensor::new(&[[1f32, 1.]], &dev).unwrap();
    let o = nest_model::overlap_prior(&soft, &v2, None).unwrap();
    close_to(scalar(&o), (0.25 / 2.0) / 3.0, 1e-6);
    // Disjoint groups: nothing.
    let apart = Tensor::new(&[[[1f32, 0., 0.], [0., 1., 0.]]], &dev).unwrap();
    assert_eq!(
        scalar(&nest_model::overlap_prior(&apart, &v2, None).unwrap()),
        0.0
    );
}
