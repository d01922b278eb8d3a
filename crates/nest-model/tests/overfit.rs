//! A tiny composition (encoder → target feature → predictor → loss) overfits four fixed
//! straight-line samples: the training loss falls by more than 90 % and the winning mode's ADE
//! below a tenth of its start within a few hundred AdamW steps.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use candle_core::{DType, Device, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW, VarMap};
use common::{param_count, vb};
use nest_model::{AgentEncoder, MultiModalPredictor, NestConfig, NestLoss, target_feature};

const DT: f32 = 0.4;

/// Four samples, three agent slots (target, one neighbour, one padded), straight lines.
fn batch(cfg: &NestConfig) -> (Tensor, Tensor, Tensor, Tensor, Tensor, Tensor) {
    let (b, n, th, tf) = (4, 3, cfg.t_h, cfg.t_f);
    let speeds = [1.0f32, 1.5, 0.8, 2.0];
    let headings = [0.0f32, 0.3, -0.5, 1.0];
    let mut agents = vec![0f32; b * n * th * 8];
    let mut mask = vec![0f32; b * n * th];
    let mut valid = vec![0f32; b * n];
    let mut future = vec![0f32; b * tf * 2];
    for s in 0..b {
        let (vx, vy) = (speeds[s] * headings[s].cos(), speeds[s] * headings[s].sin());
        for a in 0..2 {
            valid[s * n + a] = 1.0;
            // The neighbour walks in parallel, one metre to the side, a bit slower.
            let (ox, oy, f) = if a == 0 {
                (0.0, 0.0, 1.0)
            } else {
                (0.0, 1.0, 0.8)
            };
            for t in 0..th {
                let tau = (t as f32 - (th - 1) as f32) * DT;
                let o = ((s * n + a) * th + t) * 8;
                let feat = [
                    ox + f * vx * tau,
                    oy + f * vy * tau,
                    f * vx,
                    f * vy,
                    0.0,
                    0.0,
                    headings[s].sin(),
                    headings[s].cos(),
                ];
                agents[o..o + 8].copy_from_slice(&feat);
                mask[(s * n + a) * th + t] = 1.0;
            }
        }
        for j in 0..tf {
            let tau = (j + 1) as f32 * DT;
            future[(s * tf + j) * 2] = vx * tau;
            future[(s * tf + j) * 2 + 1] = vy * tau;
        }
    }
    let dev = Device::Cpu;
    (
        Tensor::from_vec(agents, (b, n, th, 8), &dev).unwrap(),
        Tensor::from_vec(mask, (b, n, th), &dev).unwrap(),
        Tensor::from_vec(valid, (b, n), &dev).unwrap(),
        Tensor::zeros((b, n), DType::U32, &dev).unwrap(),
        Tensor::from_vec(future, (b, tf, 2), &dev).unwrap(),
        Tensor::ones((b, tf), DType::F32, &dev).unwrap(),
    )
}

#[test]
fn encoder_predictor_loss_overfits_four_straight_lines() {
    let cfg = NestConfig {
        hidden: 32,
        heads: 2,
        encoder_layers: 1,
        ffn_hidden: 64,
        modes: 3,
        t_h: 8,
        t_f: 12,
        ..common::v1_default()
    };
    let varmap = VarMap::new();
    let encoder = AgentEncoder::new(&cfg, vb(&varmap).pp("agent_encoder")).unwrap();
    let predictor = MultiModalPredictor::new(&cfg, vb(&varmap).pp("predictor")).unwrap();
    let loss_fn = NestLoss::default();
    let (agents, mask, valid, class, future, future_mask) = batch(&cfg);
    let mut opt = AdamW::new(
        varmap.all_vars(),
        ParamsAdamW {
            lr: 3e-3,
            weight_decay: 0.0,
            ..ParamsAdamW::default()
        },
    )
    .unwrap();
    let step = |opt: Option<&mut AdamW>| -> (f32, f32) {
        let fa = encoder.forward(&agents, &mask, &valid, &class).unwrap();
        let f0 = target_feature(&fa).unwrap();
        // No hypergraph and no lanes in this composition: F_c = F_i = F_{a,0}.
        let pred = predictor.forward(&f0, &f0).unwrap();
        let parts = loss_fn.forward(&pred, &future, &future_mask).unwrap();
        if let Some(opt) = opt {
            opt.backward_step(&parts.total).unwrap();
        }
        (
            parts.total.to_scalar::<f32>().unwrap(),
            parts
                .min_ade
                .mean_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap(),
        )
    };
    let started = std::time::Instant::now();
    let (loss0, ade0) = step(None);
    let mut curve = vec![(0, loss0, ade0)];
    for i in 1..=400 {
        let (loss, ade) = step(Some(&mut opt));
        if i % 50 == 0 {
            curve.push((i, loss, ade));
        }
    }
    let (loss1, ade1) = step(None);
    eprintln!(
        "params {}; loss/minADE curve {curve:?}; final {loss1:.4} / {ade1:.4}; {:.2} s",
        param_count(&varmap),
        started.elapsed().as_secs_f32()
    );
    assert!(loss0 > 0.0);
    assert!(loss0 - loss1 > 0.9 * loss0, "loss {loss0} -> {loss1}");
    assert!(ade1 < 0.1 * ade0, "minADE {ade0} -> {ade1}");
}
