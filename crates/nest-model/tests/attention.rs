//! `MultiHeadAttention`: PyTorch parameter names and shapes, agreement with a hand-written
//! reference of `torch.nn.MultiheadAttention`'s computation, key padding semantics.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use common::{Rng, assert_every_var_has_grad, max_abs_diff, random_scalar, vb};
use nest_model::{ModelError, MultiHeadAttention};

fn values(varmap: &VarMap, name: &str) -> Vec<f32> {
    let vars = varmap.data().lock().unwrap();
    vars[name]
        .as_tensor()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap()
}

/// torch.nn.MultiheadAttention(d, h, batch_first=True) forward, written out in f64 loops.
/// `valid[b][j] = false` masks key j (PyTorch key_padding_mask = True).
#[allow(clippy::too_many_arguments)]
fn reference(
    varmap: &VarMap,
    d: usize,
    h: usize,
    q: &[f32],
    k: &[f32],
    v: &[f32],
    b: usize,
    lq: usize,
    lk: usize,
    valid: &[Vec<bool>],
) -> Vec<f32> {
    let weight: Vec<Vec<f64>> = valid
        .iter()
        .map(|row| row.iter().map(|&x| f64::from(u8::from(x))).collect())
        .collect();
    reference_weighted(varmap, d, h, q, k, v, b, lq, lk, &weight)
}

/// The same computation with real key weights `m`: attention weights `m_j e^{s_j} / Σ_k m_k e^{s_k}`
/// (0/1 weights are the key padding mask).
#[allow(clippy::too_many_arguments)]
fn reference_weighted(
    varmap: &VarMap,
    d: usize,
    h: usize,
    q: &[f32],
    k: &[f32],
    v: &[f32],
    b: usize,
    lq: usize,
    lk: usize,
    weight: &[Vec<f64>],
) -> Vec<f32> {
    let w = values(varmap, "in_proj_weight");
    let bias = values(varmap, "in_proj_bias");
    let wo = values(varmap, "out_proj.weight");
    let bo = values(varmap, "out_proj.bias");
    let dh = d / h;
    let proj = |x: &[f32], rows: usize, part: usize| -> Vec<f64> {
        let mut out = vec![0f64; rows * d];
        for r in 0..rows {
            for o in 0..d {
                let mut s = bias[part * d + o] as f64;
                for i in 0..d {
                    s += w[(part * d + o) * d + i] as f64 * x[r * d + i] as f64;
                }
                out[r * d + o] = s;
            }
        }
        out
    };
    let mut result = vec![0f32; b * lq * d];
    for bi in 0..b {
        let qp = proj(&q[bi * lq * d..(bi + 1) * lq * d], lq, 0);
        let kp = proj(&k[bi * lk * d..(bi + 1) * lk * d], lk, 1);
        let vp = proj(&v[bi * lk * d..(bi + 1) * lk * d], lk, 2);
        for i in 0..lq {
            let mut concat = vec![0f64; d];
            for head in 0..h {
                let mut scores = vec![0f64; lk];
                for (j, s) in scores.iter_mut().enumerate() {
                    let mut dot = 0.0;
                    for c in 0..dh {
                        dot += qp[i * d + head * dh + c] * kp[j * d + head * dh + c];
                    }
                    *s = dot / (dh as f64).sqrt();
                }
                let m = scores.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                let e: Vec<f64> = scores
                    .iter()
                    .zip(&weight[bi])
                    .map(|(s, w)| w * (s - m).exp())
                    .collect();
                let z: f64 = e.iter().sum();
                for c in 0..dh {
                    concat[head * dh + c] =
                        (0..lk).map(|j| e[j] / z * vp[j * d + head * dh + c]).sum();
                }
            }
            for o in 0..d {
                let mut s = bo[o] as f64;
                for c in 0..d {
                    s += wo[o * d + c] as f64 * concat[c];
                }
                result[(bi * lq + i) * d + o] = s as f32;
            }
        }
    }
    result
}

#[test]
fn parameters_are_named_and_shaped_like_pytorch() {
    let varmap = VarMap::new();
    let _ = MultiHeadAttention::new(8, 2, vb(&varmap)).unwrap();
    let vars = varmap.data().lock().unwrap();
    let mut got: Vec<(String, Vec<usize>)> = vars
        .iter()
        .map(|(n, v)| (n.clone(), v.dims().to_vec()))
        .collect();
    got.sort();
    assert_eq!(
        got,
        vec![
            ("in_proj_bias".to_string(), vec![24]),
            ("in_proj_weight".to_string(), vec![24, 8]),
            ("out_proj.bias".to_string(), vec![8]),
            ("out_proj.weight".to_string(), vec![8, 8]),
        ]
    );
}

#[test]
fn matches_the_reference_computation_with_and_without_masks() {
    let (b, lq, lk, d, h) = (2, 3, 4, 8, 2);
    let varmap = VarMap::new();
    let attn = MultiHeadAttention::new(d, h, vb(&varmap)).unwrap();
    // Non-zero biases so that every parameter matters in the comparison.
    {
        let vars = varmap.data().lock().unwrap();
        let mut rng = Rng::new(7);
        for name in ["in_proj_bias", "out_proj.bias"] {
            let var = &vars[name];
            var.set(&(rng.tensor(var.dims()) * 0.5).unwrap()).unwrap();
        }
    }
    let mut rng = Rng::new(1);
    let (q, k, v) = (
        rng.vec(b * lq * d),
        rng.vec(b * lk * d),
        rng.vec(b * lk * d),
    );
    let t = |x: &[f32], l: usize| Tensor::from_vec(x.to_vec(), (b, l, d), &Device::Cpu).unwrap();
    let (qt, kt, vt) = (t(&q, lq), t(&k, lk), t(&v, lk));

    let all = vec![vec![true; lk]; b];
    let out = attn.forward(&qt, &kt, &vt, None).unwrap();
    let want = reference(&varmap, d, h, &q, &k, &v, b, lq, lk, &all);
    let want = Tensor::from_vec(want, (b, lq, d), &Device::Cpu).unwrap();
    assert!(
        max_abs_diff(&out, &want) < 1e-5,
        "{}",
        max_abs_diff(&out, &want)
    );

    let valid = vec![
        vec![true, false, true, false],
        vec![false, false, false, true],
    ];
    let mask: Vec<f32> = valid.iter().flatten().map(|&x| x as u8 as f32).collect();
    let mask = Tensor::from_vec(mask, (b, lk), &Device::Cpu).unwrap();
    let (out, weights) = attn
        .forward_with_weights(&qt, &kt, &vt, Some(&mask))
        .unwrap();
    let want = reference(&varmap, d, h, &q, &k, &v, b, lq, lk, &valid);
    let want = Tensor::from_vec(want, (b, lq, d), &Device::Cpu).unwrap();
    assert!(
        max_abs_diff(&out, &want) < 1e-5,
        "{}",
        max_abs_diff(&out, &want)
    );

    // Weights: [B, H, Lq, Lk], zero on masked keys, rows summing to 1.
    assert_eq!(weights.dims(), &[b, h, lq, lk]);
    let w = weights.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    for (row_index, row) in w.chunks(lk).enumerate() {
        let bi = row_index / (h * lq);
        let s: f32 = row.iter().sum();
        assert!((s - 1.0).abs() < 1e-6, "row sum {s}");
        for (j, x) in row.iter().enumerate() {
            if !valid[bi][j] {
                assert_eq!(*x, 0.0);
            }
        }
    }
}

#[test]
fn masked_keys_do_not_influence_the_output() {
    let (b, lq, lk, d) = (1, 2, 5, 8);
    let varmap = VarMap::new();
    let attn = MultiHeadAttention::new(d, 4, vb(&varmap)).unwrap();
    let mut rng = Rng::new(3);
    let q = rng.tensor(&[b, lq, d]);
    let k = rng.tensor(&[b, lk, d]);
    let v = rng.tensor(&[b, lk, d]);
    let mask = Tensor::new(&[[1f32, 1., 0., 1., 0.]], &Device::Cpu).unwrap();
    let base = attn.forward(&q, &k, &v, Some(&mask)).unwrap();
    // Replace the masked keys and values with large garbage.
    let keep = mask.unsqueeze(2).unwrap().broadcast_as((b, lk, d)).unwrap();
    let junk = (rng.tensor(&[b, lk, d]) * 1e3).unwrap();
    let k2 = keep.gt(0.5).unwrap().where_cond(&k, &junk).unwrap();
    let v2 = keep.gt(0.5).unwrap().where_cond(&v, &junk).unwrap();
    let other = attn.forward(&q, &k2, &v2, Some(&mask)).unwrap();
    assert!(max_abs_diff(&base, &other) < 1e-6);
    // Dropping the masked keys altogether gives the same result.
    let idx = Tensor::new(&[0u32, 1, 3], &Device::Cpu).unwrap();
    let k3 = k.index_select(&idx, 1).unwrap();
    let v3 = v.index_select(&idx, 1).unwrap();
    let dropped = attn.forward(&q, &k3, &v3, None).unwrap();
    assert!(max_abs_diff(&base, &dropped) < 1e-6);
}

#[test]
fn a_query_with_every_key_masked_gives_zeros_not_nan() {
    let varmap = VarMap::new();
    let attn = MultiHeadAttention::new(4, 2, vb(&varmap)).unwrap();
    {
        let vars = varmap.data().lock().unwrap();
        vars["out_proj.bias"]
            .set(&Tensor::ones(4, candle_core::DType::F32, &Device::Cpu).unwrap())
            .unwrap();
    }
    let mut rng = Rng::new(5);
    let q = rng.tensor(&[2, 3, 4]);
    let kv = rng.tensor(&[2, 2, 4]);
    let mask = Tensor::new(&[[0f32, 0.], [1., 0.]], &Device::Cpu).unwrap();
    let out = attn.forward(&q, &kv, &kv, Some(&mask)).unwrap();
    let out = out.to_vec3::<f32>().unwrap();
    assert!(out[0].iter().flatten().all(|x| *x == 0.0), "{:?}", out[0]);
    assert!(out[1].iter().flatten().all(|x| x.is_finite()));
    assert!(out[1].iter().flatten().any(|x| *x != 0.0));
}

#[test]
fn gradients_reach_every_parameter() {
    let varmap = VarMap::new();
    let attn = MultiHeadAttention::new(8, 2, vb(&varmap)).unwrap();
    let mut rng = Rng::new(9);
    let q = rng.tensor(&[2, 3, 8]);
    let kv = rng.tensor(&[2, 4, 8]);
    let mask = Tensor::new(&[[1f32, 1., 0., 1.], [1., 0., 1., 1.]], &Device::Cpu).unwrap();
    let out = attn.forward(&q, &kv, &kv, Some(&mask)).unwrap();
    assert_eq!(
        assert_every_var_has_grad(&varmap, &random_scalar(&out, &mut rng)),
        4
    );
}

#[test]
fn wrong_shapes_and_head_counts_are_reported() {
    let varmap = VarMap::new();
    assert!(matches!(
        MultiHeadAttention::new(6, 4, vb(&varmap)),
        Err(ModelError::Config { field: "heads", .. })
    ));
    let attn = MultiHeadAttention::new(8, 2, vb(&varmap)).unwrap();
    let x = Tensor::zeros((1, 2, 6), candle_core::DType::F32, &Device::Cpu).unwrap();
    match attn.forward(&x, &x, &x, None) {
        Err(ModelError::Shape {
            what: "query", got, ..
        }) => assert_eq!(got, vec![1, 2, 6]),
        other => panic!("{other:?}"),
    }
}
