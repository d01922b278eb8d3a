//! The options that make the groups form and the generators trajectories, against hand
//! computations (the relaxed winner-takes-all NLL is in `tests/loss.rs`): the hyperedge size + coverage prior
//! (a fraction, or a number of members), `β = β_max σ(z)` and the floored `β` with their logits,
//! `Π_α`'s scene input, the kinematic decoder, the cosine `C` (bounded whatever the
//! features' scale), the definite memberships of [`Hypergraph::membership`], the target
//! readout, the prior inside [`NestModel::loss`], and format 1's defaults read as written.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use common::{Scenes, flat, scene_batch, vb};
use nest_model::{
    ALPHA_RANKS, ALPHA_SD_EPS, AlphaContext, Clustering, ClusteringMode, ClusteringScore,
    HypergraphForming, HypergraphPooling, ModelError, NestConfig, NestLoss, Readout, Sampling,
    SizeTarget, VertexUpdate, alpha_input, alpha_inputs, alpha_with_slope_floor, bounded_beta,
    decode_locations, floored_beta, membership_prior,
};

fn scalar(t: &Tensor) -> f64 {
    t.to_scalar::<f32>().unwrap() as f64
}

fn close(a: f64, b: f64, tol: f64) {
    assert!((a - b).abs() < tol, "{a} != {b}");
}

#[test]
fn size_and_coverage_prior_match_the_hand_computation() {
    let dev = Device::Cpu;
    // B = 3, N = 3, s = 2. Sample 0: three agents, agent 2 half in each of nothing (0.25, 0.25).
    // Sample 1: two agents, row 2 padded with garbage. Sample 2: one agent (not eligible).
    let membership = Tensor::new(
        &[
            [[1f32, 0.], [1., 1.], [0.25, 0.25]],
            [[0., 1.], [0., 1.], [1., 1.]],
            [[1., 1.], [9., 9.], [9., 9.]],
        ],
        &dev,
    )
    .unwrap();
    let valid = Tensor::new(&[[1f32, 1., 1.], [1., 1., 0.], [1., 0., 0.]], &dev).unwrap();
    let rho = 0.3;
    let got =
        scalar(&membership_prior(&membership, &valid, SizeTarget::Fraction(rho), None).unwrap());
    // Sizes: sample 0 m = (2.25/3, 1.25/3), sample 1 m = (0, 1); mean over 4 cells.
    let size = ((0.75f64 - rho).powi(2)
        + (1.25f64 / 3.0 - rho).powi(2)
        + rho.powi(2)
        + (1.0 - rho).powi(2))
        / 4.0;
    // Coverage: agent 2 of sample 0 has Σ_j p = 0.5, (1 − 0.5)² = 0.25; 5 eligible agents.
    let coverage = 0.25 / 5.0;
    close(got, size + coverage, 1e-6);
    // No eligible sample: 0.
    let lonely = Tensor::new(&[[1f32, 0., 0.]], &dev).unwrap();
    let m1 = Tensor::new(&[[[1f32, 1.], [0., 0.], [0., 0.]]], &dev).unwrap();
    assert_eq!(
        scalar(&membership_prior(&m1, &lonely, SizeTarget::Fraction(rho), None).unwrap()),
        0.0
    );

    // A target of m = 1.5 members: ρ_0 = 1.5 / 3 = 0.5 for the three-agent sample and
    // ρ_1 = min(1.5 / 2, 1) = 0.75 for the two-agent one; m = 4 caps both at 1.
    let got =
        scalar(&membership_prior(&membership, &valid, SizeTarget::Members(1.5), None).unwrap());
    let size = ((0.75f64 - 0.5).powi(2)
        + (1.25f64 / 3.0 - 0.5).powi(2)
        + 0.75f64.powi(2)
        + (1.0f64 - 0.75).powi(2))
        / 4.0;
    close(got, size + coverage, 1e-6);
    let got =
        scalar(&membership_prior(&membership, &valid, SizeTarget::Members(4.0), None).unwrap());
    let size = ((0.75f64 - 1.0).powi(2) + (1.25f64 / 3.0 - 1.0).powi(2) + 1.0 + 0.0) / 4.0;
    close(got, size + coverage, 1e-6);
}

#[test]
fn bounded_beta_and_its_logit() {
    let dev = Device::Cpu;
    let z = Tensor::new(&[0f32, 2.0, -3.0, 40.0, -40.0], &dev).unwrap();
    let bm = 0.05;
    let (beta, logit) = bounded_beta(&z, bm).unwrap();
    let (beta, logit) = (flat(&beta), flat(&logit));
    for (i, zi) in [0f64, 2.0, -3.0, 40.0, -40.0].into_iter().enumerate() {
        let b = bm / (1.0 + (-zi).exp());
        close(beta[i] as f64, b, 1e-7);
        let l = (b / (1.0 - b)).ln();
        close(logit[i] as f64, l, 1e-3 * l.abs().max(1.0));
        assert!(beta[i] <= bm as f32, "β = {}", beta[i]);
    }
    // z = 0: β = 0.025, logit = ln(0.025 / 0.975).
    close(logit[0] as f64, (0.025f64 / 0.975).ln(), 1e-5);
}

/// `α = σ(z)` with the slope floor `κ`: the value is the sigmoid exactly, the gradient
/// `max(σ(z)(1 − σ(z)), κ)`, hand-computed: at z = −9 the sigmoid's slope is 1.2338e-4
/// (σ(−9) = 1.2339e-4), at z = 0 0.25, at z = 3 0.045177 (σ(3) = 0.952574).
#[test]
fn alpha_slope_floor_keeps_the_value_and_lifts_only_a_flat_slope() {
    let dev = Device::Cpu;
    let zs = [-9f32, 0.0, 3.0];
    let sigma = [1.2339e-4f64, 0.5, 0.952574];
    let plain = [1.2338e-4f64, 0.25, 0.045177];
    for (kappa, slopes) in [(0.0, plain), (0.05, [0.05, 0.25, 0.05])] {
        let z = candle_core::Var::new(&zs, &dev).unwrap();
        let alpha = alpha_with_slope_floor(z.as_tensor(), kappa).unwrap();
        let grads = alpha.sum_all().unwrap().backward().unwrap();
        let g = flat(grads.get(z.as_tensor()).unwrap());
        for (i, a) in flat(&alpha).into_iter().enumerate() {
            close(a as f64, sigma[i], 1e-6);
            close(g[i] as f64, slopes[i], 1e-6);
        }
    }
}

#[test]
fn floored_beta_stays_in_the_newman_watts_band_with_its_logit() {
    let dev = Device::Cpu;
    let zs = [0f64, 2.0, -3.0, 40.0, -40.0];
    let z = Tensor::new(&zs.map(|v| v as f32), &dev).unwrap();
    let (lo, hi) = (0.01, 0.05);
    let (beta, logit) = floored_beta(&z, lo, hi).unwrap();
    let (beta, logit) = (flat(&beta), flat(&logit));
    for (i, zi) in zs.into_iter().enumerate() {
        let b = lo + (hi - lo) / (1.0 + (-zi).exp());
        close(beta[i] as f64, b, 1e-7);
        close(logit[i] as f64, (b / (1.0 - b)).ln(), 1e-4);
        assert!(beta[i] as f64 >= lo - 1e-9 && beta[i] as f64 <= hi + 1e-9);
    }
    // z = −40: the floor itself, ln(0.01 / 0.99); z = 0: the middle of the band, 0.03.
    close(beta[4] as f64, 0.01, 1e-9);
    close(beta[0] as f64, 0.03, 1e-7);
    // The forming module with the floor: every valid agent's β in [β_min, β_max].
    let cfg = NestConfig {
        beta_min: lo,
        ..group_cfg()
    };
    let varmap = VarMap::new();
    let f = HypergraphForming::new(
        &common::with_clustering(&cfg, ClusteringMode::Prototypes),
        vb(&varmap),
    )
    .unwrap();
    for scale in [1.0f32, 1000.0] {
        let s = scenes(scale);
        let g = f
            .forward(&s.fa, &s.valid, &s.pos, &s.ids, Sampling::Eval { seed: 1 })
            .unwrap();
        for (b, v) in flat(&g.beta).into_iter().zip(flat(&s.valid)) {
            if v > 0.5 {
                assert!(
                    (lo as f32 - 1e-7..=hi as f32 + 1e-7).contains(&b),
                    "β = {b}"
                );
            } else {
                assert_eq!(b, 0.0);
            }
        }
    }
}

#[test]
fn kinematic_decoder_integrates_accelerations_twice() {
    let dev = Device::Cpu;
    // B = 1, K = 2, t_f = 3; mode 0: a = (1, 0) every step; mode 1: a = (0, 2) at step 0 only.
    let a = Tensor::new(
        &[[
            [[1f32, 0.], [1., 0.], [1., 0.]],
            [[0., 2.], [0., 0.], [0., 0.]],
        ]],
        &dev,
    )
    .unwrap();
    let dt = 0.5;
    let mu = decode_locations(&a, dt).unwrap();
    assert_eq!(mu.dims(), &[1, 2, 3, 2]);
    let mu = flat(&mu);
    // Constant a: Σ_{w ≤ t} (t − w + 1) a Δt² = 0.25, 0.75, 1.5 (= a Δt² n(n + 1)/2).
    let want_0 = [0.25f32, 0.75, 1.5];
    // One impulse at step 0: (t + 1) · 2 · 0.25 = 0.5, 1.0, 1.5.
    let want_1 = [0.5f32, 1.0, 1.5];
    for t in 0..3 {
        assert!((mu[t * 2] - want_0[t]).abs() < 1e-6, "{mu:?}");
        assert_eq!(mu[t * 2 + 1], 0.0);
        assert_eq!(mu[6 + t * 2], 0.0);
        assert!((mu[6 + t * 2 + 1] - want_1[t]).abs() < 1e-6, "{mu:?}");
    }
}

fn group_cfg() -> NestConfig {
    NestConfig {
        hidden: 16,
        heads: 2,
        hyperedges: 4,
        modes: 3,
        clustering: Clustering::Prototypes {
            score: ClusteringScore::Cosine { temperature: 0.25 },
        },
        beta_max: 0.05,
        readout: Readout::Target,
        ..common::v1_default()
    }
}

fn scenes(scale: f32) -> Scenes {
    let mut s = scene_batch(&[(5, 2, 1, "a"), (9, 0, 2, "b"), (3, 1, 3, "c")], 0, 16);
    s.fa = (s.fa * scale as f64).unwrap();
    s
}

#[test]
fn cosine_c_cannot_saturate_and_beta_stays_below_beta_max() {
    let cfg = group_cfg();
    let varmap = VarMap::new();
    let f = HypergraphForming::new(
        &common::with_clustering(&cfg, ClusteringMode::Prototypes),
        vb(&varmap),
    )
    .unwrap();
    let (lo, hi) = (
        1.0 / (1.0 + (1.0f64 / 0.25).exp()),
        1.0 / (1.0 + (-1.0f64 / 0.25).exp()),
    );
    for scale in [1.0f32, 1000.0] {
        let s = scenes(scale);
        let g = f
            .forward(&s.fa, &s.valid, &s.pos, &s.ids, Sampling::Eval { seed: 1 })
            .unwrap();
        let valid = flat(&s.valid);
        let c = flat(&g.clustering);
        for (k, &x) in c.iter().enumerate() {
            if valid[k / 4] > 0.5 {
                assert!(
                    (x as f64) >= lo - 1e-6 && (x as f64) <= hi + 1e-6,
                    "C = {x}"
                );
            }
        }
        for (b, v) in flat(&g.beta).into_iter().zip(&valid) {
            assert!((0.0..=0.05 + 1e-7).contains(&(b as f64)), "β = {b}");
            if *v < 0.5 {
                assert_eq!(b, 0.0);
            }
        }
        // Definite memberships: exactly [C ≥ α] on valid rows (forward value of the STE).
        let alpha = flat(&g.alpha);
        let m = flat(&g.membership);
        for (k, (&mk, &ck)) in m.iter().zip(&c).enumerate() {
            let row = k / 4;
            let want = if valid[row] > 0.5 && ck >= alpha[row] {
                1.0
            } else {
                0.0
            };
            assert_eq!(mk, want, "entry {k}");
        }
    }
}

/// The forming module of `cfg` on [`scenes`], and the summed absolute gradient of the size prior
/// (`ρ` 0.3) for each parameter in `names`.
fn prior_gradients(cfg: &NestConfig, names: &[&str]) -> (VarMap, Vec<f32>) {
    let varmap = VarMap::new();
    let f = HypergraphForming::new(
        &common::with_clustering(cfg, ClusteringMode::Prototypes),
        vb(&varmap),
    )
    .unwrap();
    let s = scenes(1.0);
    let g = f
        .forward(&s.fa, &s.valid, &s.pos, &s.ids, Sampling::Eval { seed: 1 })
        .unwrap();
    let prior = membership_prior(&g.membership, &s.valid, SizeTarget::Fraction(0.3), None).unwrap();
    let grads = prior.backward().unwrap();
    let sums = {
        let vars = varmap.data().lock().unwrap();
        names
            .iter()
            .map(|name| {
                let v = vars.get(*name).unwrap();
                flat(&grads.get(v).unwrap().abs().unwrap()).iter().sum()
            })
            .collect()
    };
    (varmap, sums)
}

#[test]
fn membership_prior_reaches_c_and_alpha_through_the_ste() {
    let names = ["prototypes", "w_q.weight", "pi_alpha.2.weight"];
    let (_, sums) = prior_gradients(&group_cfg(), &names);
    for (name, gsum) in names.iter().zip(sums) {
        assert!(gsum > 0.0, "no gradient for {name}");
    }
}

#[test]
fn target_readout_is_the_target_vertex() {
    let cfg = group_cfg();
    let (fv, pv) = (VarMap::new(), VarMap::new());
    let f = HypergraphForming::new(&cfg, vb(&fv)).unwrap();
    let p = HypergraphPooling::new(&cfg, vb(&pv)).unwrap();
    let s = scenes(1.0);
    let g = f
        .forward(&s.fa, &s.valid, &s.pos, &s.ids, Sampling::Eval { seed: 1 })
        .unwrap();
    let out = p.forward(&s.fa, &s.valid, &g, None).unwrap();
    let v0 = out.vertices.narrow(1, 0, 1).unwrap().squeeze(1).unwrap();
    assert_eq!(flat(&out.interaction), flat(&v0));
    // The mean readout of the same weights differs (it averages the scene).
    let mean_cfg = NestConfig {
        readout: Readout::Mean,
        ..cfg
    };
    let pm = HypergraphPooling::new(&mean_cfg, vb(&pv)).unwrap();
    let mean = pm.forward(&s.fa, &s.valid, &g, None).unwrap();
    assert_ne!(flat(&mean.interaction), flat(&v0));
}

#[test]
fn centred_cosine_c_is_symmetric_for_two_agents_and_one_half_for_one() {
    // Centred queries of a two-agent scene are opposite (q̃_1 = −q̃_0), so cos flips sign and
    // C_1j = σ(−x) = 1 − C_0j for every hyperedge j; a lone agent's centred query is 0, so
    // C = σ(0) = 0.5. Padding (large garbage) must not enter the mean.
    let cfg = NestConfig {
        clustering: Clustering::Prototypes {
            score: ClusteringScore::CentredCosine { temperature: 0.1 },
        },
        ..group_cfg()
    };
    let varmap = VarMap::new();
    let f = HypergraphForming::new(
        &common::with_clustering(&cfg, ClusteringMode::Prototypes),
        vb(&varmap),
    )
    .unwrap();
    let s = scene_batch(&[(2, 3, 4, "pair"), (1, 4, 5, "lone")], 0, 16);
    let g = f
        .forward(&s.fa, &s.valid, &s.pos, &s.ids, Sampling::Eval { seed: 2 })
        .unwrap();
    let c = flat(&g.clustering); // [B = 2, N = 5, s = 4]
    let (n, m) = (5, cfg.hyperedges);
    let mut spread = 0.0f32;
    for j in 0..m {
        let (c0, c1) = (c[j], c[m + j]);
        close(f64::from(c0 + c1), 1.0, 1e-6);
        spread = spread.max((c0 - c1).abs());
        close(f64::from(c[n * m + j]), 0.5, 1e-6);
    }
    assert!(spread > 1e-3, "the two agents got the same C: {c:?}");
}

#[test]
fn residual_vertex_update_is_the_layer_norm_of_vertex_plus_update() {
    // One iteration: the `mlp` model's vertices are `M_v([F_a, agg])` itself, so with the same
    // weights the residual model's vertices must equal LN(F_a + M_v(..)) computed by hand
    // (fresh norm: weight 1, bias 0, eps 1e-5), and padded rows stay zero.
    let base = NestConfig {
        pooling_iterations: 1,
        ..group_cfg()
    };
    let (fv, pv) = (VarMap::new(), VarMap::new());
    let f = HypergraphForming::new(&base, vb(&fv)).unwrap();
    let s = scenes(1.0);
    let g = f
        .forward(&s.fa, &s.valid, &s.pos, &s.ids, Sampling::Eval { seed: 3 })
        .unwrap();
    let plain = HypergraphPooling::new(&base, vb(&pv)).unwrap();
    let update = flat(&plain.forward(&s.fa, &s.valid, &g, None).unwrap().vertices);
    let res_cfg = NestConfig {
        vertex_update: VertexUpdate::Residual,
        ..base
    };
    let residual = HypergraphPooling::new(&res_cfg, vb(&pv)).unwrap();
    let got = flat(
        &residual
            .forward(&s.fa, &s.valid, &g, None)
            .unwrap()
            .vertices,
    );
    let fa = flat(&s.fa);
    let valid = flat(&s.valid);
    let d = base.hidden;
    assert_eq!(got.len(), valid.len() * d);
    let mut checked = 0;
    for (r, &ok) in valid.iter().enumerate() {
        let row = &got[r * d..(r + 1) * d];
        if ok == 0.0 {
            assert!(row.iter().all(|&x| x == 0.0), "padded row {r} not zero");
            continue;
        }
        let x: Vec<f64> = (0..d)
            .map(|i| f64::from(fa[r * d + i]) + f64::from(update[r * d + i]))
            .collect();
        let mean = x.iter().sum::<f64>() / d as f64;
        let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / d as f64;
        for i in 0..d {
            close(f64::from(row[i]), (x[i] - mean) / (var + 1e-5).sqrt(), 1e-4);
        }
        checked += 1;
    }
    assert!(checked >= 3);
    // The residual path keeps the vertex: zeroing the update would still leave LN(F_a) ≠ 0.
    assert_ne!(got, update);
}

#[test]
fn scene_alpha_input_is_the_row_with_the_valid_agents_mean_and_sd() {
    // One sample, three real agents and one padded row, two hyperedges:
    // C = [[0.2, 0.9], [0.4, 0.6], [0.9, 0.3], [0 (padded), 0]].
    // Column 0: mean (0.2 + 0.4 + 0.9) / 3 = 0.5, population variance
    // (0.09 + 0.01 + 0.16) / 3 = 0.26 / 3; column 1: mean 0.6, variance (0.09 + 0 + 0.09) / 3 = 0.06.
    let dev = Device::Cpu;
    let c = Tensor::new(&[[[0.2f32, 0.9], [0.4, 0.6], [0.9, 0.3], [0.0, 0.0]]], &dev).unwrap();
    let valid = Tensor::new(&[[1.0f32, 1.0, 1.0, 0.0]], &dev).unwrap();
    let row = alpha_input(AlphaContext::Row, &c, &valid).unwrap();
    assert_eq!(flat(&row), flat(&c));
    let x = alpha_input(AlphaContext::Scene, &c, &valid).unwrap();
    assert_eq!(x.dims(), &[1, 4, 7]);
    let (sd0, sd1) = (
        (0.26f64 / 3.0 + ALPHA_SD_EPS).sqrt(),
        (0.06f64 + ALPHA_SD_EPS).sqrt(),
    );
    let want = [0.5, 0.6, sd0, sd1, 3.0f64.ln()];
    let got = flat(&x);
    for i in 0..4 {
        // Columns 0-1 are the row itself; 2-6 are the same scene statistics on every row.
        close(got[7 * i] as f64, flat(&c)[2 * i] as f64, 1e-7);
        close(got[7 * i + 1] as f64, flat(&c)[2 * i + 1] as f64, 1e-7);
        for (j, w) in want.iter().enumerate() {
            close(got[7 * i + 2 + j] as f64, *w, 1e-6);
        }
    }
    // A lone agent: mean = its row, sd = sqrt(ε) (finite gradient), ln 1 = 0.
    let one = Tensor::new(&[[[0.7f32, 0.1]]], &dev).unwrap();
    let x1 = flat(
        &alpha_input(
            AlphaContext::Scene,
            &one,
            &Tensor::new(&[[1.0f32]], &dev).unwrap(),
        )
        .unwrap(),
    );
    for (g, w) in x1
        .iter()
        .zip([0.7, 0.1, 0.7, 0.1, ALPHA_SD_EPS.sqrt(), ALPHA_SD_EPS.sqrt()])
    {
        close(*g as f64, w, 1e-6);
    }
    // The module builds `pi_alpha.0` with 3 s + 1 inputs, and α reaches the valid rows.
    assert_pi_alpha_built(AlphaContext::Scene, |s| 3 * s + 1);
}

/// A forming module with `context` builds `pi_alpha.0.weight [d, width(s)]`, and the size
/// prior's gradient reaches it.
fn assert_pi_alpha_built(context: AlphaContext, width: impl Fn(usize) -> usize) {
    let cfg = NestConfig {
        alpha_context: context,
        clustering: Clustering::Prototypes {
            score: ClusteringScore::CentredCosine { temperature: 0.25 },
        },
        ..group_cfg()
    };
    let (varmap, sums) = prior_gradients(&cfg, &["pi_alpha.0.weight"]);
    assert_eq!(
        varmap.data().lock().unwrap()["pi_alpha.0.weight"].dims(),
        &[cfg.hidden, width(cfg.hyperedges)]
    );
    assert!(
        sums[0] > 0.0 && sums[0].is_finite(),
        "{context:?}: gradient of pi_alpha.0: {}",
        sums[0]
    );
}

#[test]
fn ranked_alpha_input_adds_the_largest_values_of_each_column() {
    // The sample of the scene test: C = [[0.2, 0.9], [0.4, 0.6], [0.9, 0.3], [0 (padded), 0]],
    // with R = 4 ranks. Column 0 sorted: 0.9, 0.4, 0.2 and, beyond the 3 agents, 0; column 1:
    // 0.9, 0.6, 0.3, 0. Rank-major: [C_(1),0, C_(1),1, C_(2),0, C_(2),1, ...].
    assert_eq!(ALPHA_RANKS, 4);
    let dev = Device::Cpu;
    let c = Tensor::new(&[[[0.2f32, 0.9], [0.4, 0.6], [0.9, 0.3], [0.0, 0.0]]], &dev).unwrap();
    let valid = Tensor::new(&[[1.0f32, 1.0, 1.0, 0.0]], &dev).unwrap();
    let scene = flat(&alpha_input(AlphaContext::Scene, &c, &valid).unwrap());
    let x = alpha_input(AlphaContext::Ranked, &c, &valid).unwrap();
    let width = alpha_inputs(AlphaContext::Ranked, 2);
    assert_eq!(width, 7 + 8);
    assert_eq!(x.dims(), &[1, 4, width]);
    let got = flat(&x);
    let ranks = [0.9f32, 0.9, 0.4, 0.6, 0.2, 0.3, 0.0, 0.0];
    for i in 0..4 {
        assert_eq!(&got[width * i..width * i + 7], &scene[7 * i..7 * i + 7]);
        assert_eq!(&got[width * i + 7..width * (i + 1)], &ranks);
    }
    // A padded agent with a large value never ranks (it is masked), and a batch narrower than
    // R (two rows) is padded with zeros.
    let c2 = Tensor::new(&[[[0.3f32], [0.95]]], &dev).unwrap();
    let v2 = Tensor::new(&[[1.0f32, 0.0]], &dev).unwrap();
    let x2 = flat(&alpha_input(AlphaContext::Ranked, &c2, &v2).unwrap());
    assert_eq!(x2.len(), 2 * alpha_inputs(AlphaContext::Ranked, 1));
    assert_eq!(&x2[4..8], &[0.3, 0.0, 0.0, 0.0]);
    // The gradient of C_(r),j reaches the entry that holds it: d(sum of the rank-1 values)/dC
    // is 1 at the column maxima (0.9 of agent 2 in column 0, 0.9 of agent 0 in column 1).
    let var = candle_core::Var::from_tensor(&c).unwrap();
    let y = alpha_input(AlphaContext::Ranked, var.as_tensor(), &valid).unwrap();
    let top1 = y
        .narrow(2, 7, 2)
        .unwrap()
        .narrow(1, 0, 1)
        .unwrap()
        .sum_all()
        .unwrap();
    let grads = top1.backward().unwrap();
    let g = flat(grads.get(var.as_tensor()).unwrap());
    assert_eq!(g, vec![0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
    // Π_α is built with (3 + R) s + 1 inputs and gets a gradient.
    assert_pi_alpha_built(AlphaContext::Ranked, |s| (3 + ALPHA_RANKS) * s + 1);
}

/// A format-1 file that leaves a field out reads it as format 1's default (the model before
/// issue 12), and this schema's folded fields are validated.
#[test]
fn format_1_defaults_read_as_written_and_folded_fields_are_validated() {
    let old = NestConfig::from_v1_json(r#"{"modes": 20, "t_h": 8}"#).unwrap();
    assert_eq!(
        old.clustering,
        Clustering::Prototypes {
            score: ClusteringScore::SigmoidDot
        }
    );
    assert_eq!(old.readout, Readout::Mean);
    assert_eq!(old.vertex_update, VertexUpdate::Mlp);
    assert_eq!(old.alpha_context, AlphaContext::Row);
    assert_eq!(old.size_prior, None);
    assert_eq!(old.beta_min, 0.0);
    assert_eq!(old.decoder, nest_model::Decoder::Offsets);
    assert_eq!((old.beta_max, old.ste_temperature), (1.0, 0.1));
    assert_eq!(old.wta_epsilon, 0.0);
    assert_eq!(NestLoss::for_config(&old), NestLoss::default());
    for (json, field) in [
        (r#"{"beta_max": 0.0}"#, "beta_max"),
        (r#"{"beta_max": 1.5}"#, "beta_max"),
        (r#"{"wta_epsilon": 1.0}"#, "wta_epsilon"),
        (r#"{"ste_temperature": 0.0}"#, "ste_temperature"),
        (
            r#"{"clustering": {"anchored": {"sigma": 0.0}}}"#,
            "clustering",
        ),
        (
            r#"{"clustering": {"prototypes": {"score": {"cosine": {"temperature": -1.0}}}}}"#,
            "clustering",
        ),
        (
            r#"{"size_prior": {"weight": -0.1, "target": {"members": 3.0}}}"#,
            "size_prior",
        ),
        (
            r#"{"size_prior": {"weight": 1.0, "target": {"fraction": 1.5}}}"#,
            "size_prior",
        ),
        (
            r#"{"size_prior": {"weight": 1.0, "target": {"members": 0.0}}}"#,
            "size_prior",
        ),
        (r#"{"beta_min": 0.05, "beta_max": 0.05}"#, "beta_min"),
        (r#"{"beta_min": -0.01}"#, "beta_min"),
    ] {
        match NestConfig::from_json(json) {
            Err(ModelError::Config { field: f, .. }) => assert_eq!(f, field, "{json}"),
            other => panic!("{json}: {other:?}"),
        }
    }
    // Format 1's own checks of the parameters that folding drops.
    for (json, field) in [
        (r#"{"clustering_temperature": -1.0}"#, "clustering"),
        (r#"{"size_prior_weight": -0.1}"#, "size_prior"),
        (r#"{"size_prior_density": 1.5}"#, "size_prior"),
        (
            r#"{"size_prior_weight": 1.0, "size_prior_members": 0.0}"#,
            "size_prior",
        ),
    ] {
        match NestConfig::from_v1_json(json) {
            Err(ModelError::Config { field: f, .. }) => assert_eq!(f, field, "{json}"),
            other => panic!("{json}: {other:?}"),
        }
    }
}
