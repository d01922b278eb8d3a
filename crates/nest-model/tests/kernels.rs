//! The fused kernels of the fast training step against independent references: values and
//! gradients of `layer_norm` and `linear` against candle's autograd of the same functions
//! written from primitives (`torch.nn.LayerNorm` / `torch.nn.Linear`'s formulas), the layer
//! norm's gradient against central finite differences, and the sharded training step's loss
//! and gradient against the reference step's on real samples.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use candle_core::{D, DType, Device, Tensor, Var};
use candle_nn::VarMap;
use nest_data::eth_ucy::{EthUcy, Fold, bundled_root};
use nest_data::{Dataset, Sample, SampleSpec, Split};
use nest_model::kernels;
use nest_model::{
    NestConfig, NestLoss, NestModel, StepSampling, TrainStep, batch_gradients, seeded_var_builder,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random(shape: &[usize], seed: u64, scale: f32) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n: usize = shape.iter().product();
    (0..n).map(|_| rng.random_range(-scale..scale)).collect()
}

fn var(data: Vec<f32>, shape: &[usize]) -> Var {
    Var::from_tensor(&Tensor::from_vec(data, shape, &Device::Cpu).unwrap()).unwrap()
}

fn values(t: &Tensor) -> Vec<f32> {
    t.flatten_all().unwrap().to_vec1::<f32>().unwrap()
}

/// `max |a − b| / max(1, max |b|)`.
fn rel_err(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(1f32, |m, v| m.max(v.abs()));
    a.iter().zip(b).fold(0f32, |m, (x, y)| m.max((x - y).abs())) / scale
}

/// `torch.nn.LayerNorm`'s formula from candle primitives: `(x − μ) / sqrt(σ² + ε) · w + b`.
fn layer_norm_reference(x: &Tensor, w: &Tensor, b: &Tensor, eps: f64) -> Tensor {
    let d = x.dim(D::Minus1).unwrap() as f64;
    let mean = (x.sum_keepdim(D::Minus1).unwrap() / d).unwrap();
    let centred = x.broadcast_sub(&mean).unwrap();
    let var = (centred.sqr().unwrap().sum_keepdim(D::Minus1).unwrap() / d).unwrap();
    let normed = centred
        .broadcast_div(&(var + eps).unwrap().sqrt().unwrap())
        .unwrap();
    normed.broadcast_mul(w).unwrap().broadcast_add(b).unwrap()
}

/// `Σ y ⊙ r` for a fixed random `r`: a scalar whose gradient with respect to `y` is `r`.
fn project(y: &Tensor, seed: u64) -> Tensor {
    let r = Tensor::from_vec(random(y.dims(), seed, 1.0), y.dims(), &Device::Cpu).unwrap();
    (y * r).unwrap().sum_all().unwrap()
}

#[test]
fn layer_norm_matches_the_composed_formula_and_its_gradient() {
    let (r, d) = (37, 24);
    let x = var(random(&[r, d], 1, 3.0), &[r, d]);
    let w = var(random(&[d], 2, 1.5), &[d]);
    let b = var(random(&[d], 3, 0.5), &[d]);
    let eps = 1e-5;
    let reference = layer_norm_reference(x.as_tensor(), w.as_tensor(), b.as_tensor(), eps);
    let fused = kernels::layer_norm(x.as_tensor(), w.as_tensor(), b.as_tensor(), eps).unwrap();
    assert!(rel_err(&values(&fused), &values(&reference)) < 1e-5);

    let g_ref = project(&reference, 9).backward().unwrap();
    let g_fused = project(&fused, 9).backward().unwrap();
    for (name, v) in [("x", &x), ("weight", &w), ("bias", &b)] {
        let a = values(g_fused.get(v.as_tensor()).unwrap());
        let e = values(g_ref.get(v.as_tensor()).unwrap());
        let err = rel_err(&a, &e);
        assert!(err < 1e-4, "d/d{name}: relative error {err}");
    }
}

#[test]
fn layer_norm_gradient_matches_finite_differences() {
    let (r, d) = (5, 8);
    let xs = random(&[r, d], 11, 2.0);
    let w = Tensor::from_vec(random(&[d], 12, 1.5), d, &Device::Cpu).unwrap();
    let b = Tensor::from_vec(random(&[d], 13, 0.5), d, &Device::Cpu).unwrap();
    let loss = |data: &[f32]| -> f64 {
        let x = Tensor::from_vec(data.to_vec(), (r, d), &Device::Cpu).unwrap();
        let y = kernels::layer_norm(&x, &w, &b, 1e-5).unwrap();
        f64::from(project(&y, 14).to_scalar::<f32>().unwrap())
    };
    let x = var(xs.clone(), &[r, d]);
    let y = kernels::layer_norm(x.as_tensor(), &w, &b, 1e-5).unwrap();
    let grad = values(
        project(&y, 14)
            .backward()
            .unwrap()
            .get(x.as_tensor())
            .unwrap(),
    );
    let h = 1e-2f32;
    for i in [0, 3, 9, 17, 22, 31, 39] {
        let mut plus = xs.clone();
        plus[i] += h;
        let mut minus = xs.clone();
        minus[i] -= h;
        let fd = (loss(&plus) - loss(&minus)) / (2.0 * f64::from(h));
        let err = (f64::from(grad[i]) - fd).abs();
        assert!(
            err < 2e-3 * fd.abs().max(1.0),
            "x[{i}]: analytic {} vs finite difference {fd}",
            grad[i]
        );
    }
}

#[test]
fn linear_matches_the_composed_formula_and_its_gradient() {
    let (r, inp, out) = (29, 13, 7);
    for with_bias in [true, false] {
        let x = var(random(&[r, inp], 21, 2.0), &[r, inp]);
        let w = var(random(&[out, inp], 22, 0.5), &[out, inp]);
        let b = var(random(&[out], 23, 0.5), &[out]);
        let bias = with_bias.then(|| b.as_tensor());
        let mut reference = x.as_tensor().matmul(&w.as_tensor().t().unwrap()).unwrap();
        if let Some(b) = bias {
            reference = reference.broadcast_add(b).unwrap();
        }
        let fused = kernels::linear(x.as_tensor(), w.as_tensor(), bias).unwrap();
        assert_eq!(fused.dims(), &[r, out]);
        assert!(rel_err(&values(&fused), &values(&reference)) < 1e-5);
        let g_ref = project(&reference, 24).backward().unwrap();
        let g_fused = project(&fused, 24).backward().unwrap();
        let mut checked = vec![("x", &x), ("weight", &w)];
        if with_bias {
            checked.push(("bias", &b));
        } else {
            assert!(g_fused.get(b.as_tensor()).is_none());
        }
        for (name, v) in checked {
            let a = values(g_fused.get(v.as_tensor()).unwrap());
            let e = values(g_ref.get(v.as_tensor()).unwrap());
            let err = rel_err(&a, &e);
            assert!(
                err < 1e-5,
                "bias {with_bias}, d/d{name}: relative error {err}"
            );
        }
    }
}

#[test]
fn kernels_run_only_inside_fused_on_cpu_f32() {
    let x = Tensor::zeros((2, 3), DType::F32, &Device::Cpu).unwrap();
    assert!(!kernels::usable(&x));
    assert!(kernels::fused(|| kernels::usable(&x)));
    assert!(!kernels::fused(|| kernels::usable(
        &x.to_dtype(DType::F64).unwrap()
    )));
    assert!(
        !kernels::usable(&x),
        "the switch is restored after the scope"
    );
}

/// Real zara1 training windows for the shipped settings (every module of full NEST).
fn samples(cfg: &NestConfig, n: usize) -> Vec<Sample> {
    let spec = cfg.sample_spec(&SampleSpec::eth_ucy()).unwrap();
    let data = EthUcy::load(&bundled_root(), Fold::Zara1, Split::Train, &spec).unwrap();
    let len = data.len();
    (0..n).map(|i| data.get(i * len / n).unwrap()).collect()
}

#[test]
fn the_sharded_step_computes_the_reference_steps_loss_and_gradient() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let groups = std::fs::read_to_string(root.join("weights/eth_ucy-groups.json")).unwrap();
    let cfg = NestConfig {
        hidden: 32,
        heads: 4,
        ffn_hidden: 64,
        ..NestConfig::from_json(&groups).unwrap()
    };
    let map = VarMap::new();
    let model =
        NestModel::new(&cfg, seeded_var_builder(&map, 3, DType::F32, &Device::Cpu)).unwrap();
    let vars = map.all_vars();
    let criterion = NestLoss::for_config(&cfg);
    assert!(
        criterion.size_prior.is_some(),
        "the prior's normalisation is covered"
    );
    let batch = samples(&cfg, 21);
    let run = |step, shards| {
        batch_gradients(
            &model,
            &vars,
            &batch,
            &Device::Cpu,
            &criterion,
            step,
            shards,
            StepSampling::Eval { seed: 7 },
        )
        .unwrap()
    };
    let (g_ref, l_ref) = run(TrainStep::Reference, 1);
    for shards in [1, 2, 3] {
        let (g, l) = run(TrainStep::Sharded, shards);
        for (what, a, e) in [
            ("total", l.total, l_ref.total),
            ("nll", l.nll, l_ref.nll),
            ("ce", l.ce, l_ref.ce),
            ("min_ade", l.min_ade, l_ref.min_ade),
        ] {
            assert!(
                (a - e).abs() <= 1e-5 * e.abs().max(1.0),
                "{shards} shards, {what}: {a} vs {e}"
            );
        }
        let mut compared = 0;
        for v in &vars {
            match (g.get(v.as_tensor()), g_ref.get(v.as_tensor())) {
                (Some(a), Some(e)) => {
                    let err = rel_err(&values(a), &values(e));
                    assert!(err < 1e-4, "{shards} shards: a gradient differs by {err}");
                    compared += 1;
                }
                (None, None) => {}
                _ => panic!("{shards} shards: a variable has a gradient in one step only"),
            }
        }
        assert!(compared > 50, "only {compared} gradients compared");
    }
}

#[test]
fn self_attention_matches_the_composed_attention_and_its_gradient() {
    let (b, l, d, heads) = (5, 8, 16, 4);
    let map = VarMap::new();
    let vb = seeded_var_builder(&map, 31, DType::F32, &Device::Cpu);
    let mha = nest_model::MultiHeadAttention::new(d, heads, vb.pp("attn")).unwrap();
    // Non-zero biases, so their gradients are checked on a generic point.
    for v in map.all_vars() {
        let n = v.elem_count();
        let dims = v.dims().to_vec();
        v.set(&Tensor::from_vec(random(&[n], n as u64, 0.4), dims, &Device::Cpu).unwrap())
            .unwrap();
    }
    let x = var(random(&[b, l, d], 32, 1.5), &[b, l, d]);
    // Sequence 0 fully valid, 1 and 2 partly, 3 with no valid step, 4 with a single one.
    let mut m = vec![1f32; b * l];
    for (s, masked) in [
        (1usize, vec![0usize, 3, 7]),
        (2, vec![5, 6]),
        (3, (0..l).collect()),
        (4, (1..l).collect()),
    ] {
        for j in masked {
            m[s * l + j] = 0.0;
        }
    }
    let mask = Tensor::from_vec(m, (b, l), &Device::Cpu).unwrap();
    let x_t = x.as_tensor();
    let composed = mha.forward(x_t, x_t, x_t, Some(&mask)).unwrap();
    let fused = kernels::fused(|| mha.forward(x_t, x_t, x_t, Some(&mask))).unwrap();
    assert_eq!(fused.dims(), &[b, l, d]);
    assert!(rel_err(&values(&fused), &values(&composed)) < 1e-5);
    let g_ref = project(&composed, 33).backward().unwrap();
    let g_fused = project(&fused, 33).backward().unwrap();
    let mut checked = vec![x.clone()];
    checked.extend(map.all_vars());
    for v in &checked {
        let a = values(g_fused.get(v.as_tensor()).unwrap());
        let e = values(g_ref.get(v.as_tensor()).unwrap());
        let err = rel_err(&a, &e);
        assert!(
            err < 1e-4,
            "a gradient of shape {:?} differs by {err}",
            v.dims()
        );
    }
}

#[test]
fn linear_relu_matches_the_composed_layer_and_its_gradient() {
    let (r, inp, out) = (31, 11, 9);
    let x = var(random(&[r, inp], 41, 2.0), &[r, inp]);
    let w = var(random(&[out, inp], 42, 0.5), &[out, inp]);
    let b = var(random(&[out], 43, 0.5), &[out]);
    let reference = x
        .as_tensor()
        .matmul(&w.as_tensor().t().unwrap())
        .unwrap()
        .broadcast_add(b.as_tensor())
        .unwrap()
        .relu()
        .unwrap();
    let fused = kernels::linear_relu(x.as_tensor(), w.as_tensor(), b.as_tensor()).unwrap();
    let zeros = values(&fused).iter().filter(|v| **v == 0.0).count();
    assert!(
        zeros > r * out / 5 && zeros < r * out * 4 / 5,
        "both sides of the ReLU are covered"
    );
    assert!(rel_err(&values(&fused), &values(&reference)) < 1e-5);
    let g_ref = project(&reference, 44).backward().unwrap();
    let g_fused = project(&fused, 44).backward().unwrap();
    for (name, v) in [("x", &x), ("weight", &w), ("bias", &b)] {
        let a = values(g_fused.get(v.as_tensor()).unwrap());
        let e = values(g_ref.get(v.as_tensor()).unwrap());
        let err = rel_err(&a, &e);
        assert!(err < 1e-5, "d/d{name}: relative error {err}");
    }
}
