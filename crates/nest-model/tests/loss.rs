//! `NestLoss`: winner selection, Laplace NLL (hard and relaxed WTA) and cross-entropy against
//! hand computations, masked steps and sample without future ignored, gradients only through the winner.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use candle_core::{Device, Tensor, Var};
use nest_model::{NestLoss, Prediction};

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

#[test]
fn the_distance_target_weights_the_cross_entropy_by_softmax_of_minus_ade_over_t() {
    use nest_model::ModeTarget;
    let (p, future) = case([2., 0.]);
    let mask = Tensor::new(&[[1f32, 1.]], &Device::Cpu).unwrap();
    // ADE: mode 0 1.5, mode 1 0.25 (see nll_and_ce_match_the_hand_computation).
    let t = 0.5;
    let q0 = 1.0 / (1.0 + ((1.5f64 - 0.25) / t).exp()); // e^{-3} / (e^{-3} + e^{-0.5})
    let q1 = 1.0 - q0;
    let lse = (0.3f64.exp() + (-0.2f64).exp()).ln();
    let want = -(q0 * (0.3 - lse) + q1 * (-0.2 - lse));
    let soft = NestLoss {
        mode_target: ModeTarget::Distance { temperature: t },
        ..NestLoss::default()
    }
    .forward(&p, &future, &mask)
    .unwrap();
    close_to(scalar(&soft.ce), want, 1e-6);
    // The NLL, winner and min ADE are those of the hard target.
    let hard = NestLoss::default().forward(&p, &future, &mask).unwrap();
    close_to(scalar(&soft.nll), scalar(&hard.nll), 1e-7);
    assert_eq!(soft.winner.to_vec1::<u32>().unwrap(), vec![1]);
    // A small temperature is the winner's one-hot; a large one is uniform.
    let sharp = NestLoss {
        mode_target: ModeTarget::Distance { temperature: 1e-3 },
        ..NestLoss::default()
    }
    .forward(&p, &future, &mask)
    .unwrap();
    close_to(scalar(&sharp.ce), ce_of_mode_1(), 1e-6);
    let flat_t = NestLoss {
        mode_target: ModeTarget::Distance { temperature: 1e6 },
        ..NestLoss::default()
    }
    .forward(&p, &future, &mask)
    .unwrap();
    close_to(
        scalar(&flat_t.ce),
        -0.5 * ((0.3 - lse) + (-0.2 - lse)),
        1e-5,
    );
    // The gradient of the logits is P − q: it pushes P towards the soft target.
    let logits = Var::from_tensor(&p.logits).unwrap();
    let p2 = Prediction {
        logits: logits.as_tensor().clone(),
        ..p
    };
    let parts = NestLoss {
        mode_target: ModeTarget::Distance { temperature: t },
        ..NestLoss::default()
    }
    .forward(&p2, &future, &mask)
    .unwrap();
    let g = parts.total.backward().unwrap();
    let grad = flat(g.get(&logits).unwrap());
    let p0 = (0.3 - lse).exp();
    close_to(grad[0] as f64, p0 - q0, 1e-6);
    close_to(grad[1] as f64, (1.0 - p0) - q1, 1e-6);
}

#[test]
fn the_central_mode_adds_generator_0s_nll_on_every_sample() {
    let (p, future) = case([2., 0.]);
    let mask = Tensor::new(&[[1f32, 1.]], &Device::Cpu).unwrap();
    let ln2 = 2f64.ln();
    let nll_1 = ln2 + 0.25; // the winner's, as in relaxed_wta_weights_the_losers_by_epsilon_over_k_minus_1
    let nll_0 = 2.0 * ln2 + 1.5;
    let w = 0.7;
    let loc = Var::from_tensor(&p.loc).unwrap();
    let p2 = Prediction {
        loc: loc.as_tensor().clone(),
        ..p
    };
    let parts = NestLoss {
        central_mode_weight: w,
        ..NestLoss::default()
    }
    .forward(&p2, &future, &mask)
    .unwrap();
    close_to(scalar(&parts.nll), nll_1 + w * nll_0, 1e-6);
    // With the relaxed WTA the two weights add: (1 − ε) NLL_1 + (ε + w) NLL_0.
    let eps = 0.2;
    let both = NestLoss {
        central_mode_weight: w,
        wta_epsilon: eps,
        ..NestLoss::default()
    }
    .forward(&p2, &future, &mask)
    .unwrap();
    close_to(
        scalar(&both.nll),
        (1.0 - eps) * nll_1 + (eps + w) * nll_0,
        1e-6,
    );
    // Generator 0 loses, and still gets a gradient: d/dμ of w |y − μ| / b at step 1, x
    // (μ = 0, y = 2, b = 1) is −w / (n = 2).
    let g = parts.total.backward().unwrap();
    let grad = flat(g.get(&loc).unwrap());
    close_to(grad[2] as f64, -w / 2.0, 1e-6);
}

#[test]
fn the_central_mode_mass_moves_a_share_of_the_target_onto_generator_0() {
    use nest_model::ModeTarget;
    let (p, future) = case([2., 0.]);
    let mask = Tensor::new(&[[1f32, 1.]], &Device::Cpu).unwrap();
    // Logits 0.3, −0.2 (see nll_and_ce_match_the_hand_computation); mode 1 wins.
    let lse = (0.3f64.exp() + (-0.2f64).exp()).ln();
    let (lp0, lp1) = (0.3 - lse, -0.2 - lse);
    let beta = 0.6;
    // Winner target (0, 1) → (β, 1 − β).
    let winner = NestLoss {
        central_mode_mass: beta,
        ..NestLoss::default()
    }
    .forward(&p, &future, &mask)
    .unwrap();
    close_to(scalar(&winner.ce), -(beta * lp0 + (1.0 - beta) * lp1), 1e-6);
    // Distance target (q0, q1) → ((1 − β) q0 + β, (1 − β) q1); ADE 1.5 and 0.25, T = 0.5.
    let t = 0.5;
    let q0 = 1.0 / (1.0 + ((1.5f64 - 0.25) / t).exp());
    let (m0, m1) = ((1.0 - beta) * q0 + beta, (1.0 - beta) * (1.0 - q0));
    let logits = Var::from_tensor(&p.logits).unwrap();
    let p2 = Prediction {
        logits: logits.as_tensor().clone(),
        ..p
    };
    let soft = NestLoss {
        mode_target: ModeTarget::Distance { temperature: t },
        central_mode_mass: beta,
        ..NestLoss::default()
    }
    .forward(&p2, &future, &mask)
    .unwrap();
    close_to(scalar(&soft.ce), -(m0 * lp0 + m1 * lp1), 1e-6);
    // The NLL and the winner are untouched.
    let plain = NestLoss::default().forward(&p2, &future, &mask).unwrap();
    close_to(scalar(&soft.nll), scalar(&plain.nll), 1e-7);
    assert_eq!(soft.winner.to_vec1::<u32>().unwrap(), vec![1]);
    // The logits' gradient is P − q with the moved target, so P_0 is pushed above 1/2.
    let g = soft.total.backward().unwrap();
    let grad = flat(g.get(&logits).unwrap());
    close_to(grad[0] as f64, lp0.exp() - m0, 1e-6);
    close_to(grad[1] as f64, lp1.exp() - m1, 1e-6);
    // β = 1 puts the whole target on generator 0: CE = −log P_0.
    let all = NestLoss {
        central_mode_mass: 1.0,
        ..NestLoss::default()
    }
    .forward(&p2, &future, &mask)
    .unwrap();
    close_to(scalar(&all.ce), -lp0, 1e-6);
}
