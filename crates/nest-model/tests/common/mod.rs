//! Helpers shared by the nest-model integration tests: deterministic random tensors,
//! synthetic batches, gradient and difference checks.

#![allow(clippy::unwrap_used, clippy::expect_used, dead_code)]

use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};

/// A small deterministic generator (SplitMix64) for test data.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [-1, 1).
    pub fn uniform(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
    }

    pub fn vec(&mut self, n: usize) -> Vec<f32> {
        (0..n).map(|_| self.uniform()).collect()
    }

    pub fn tensor(&mut self, shape: &[usize]) -> Tensor {
        let n = shape.iter().product();
        Tensor::from_vec(self.vec(n), shape, &Device::Cpu).unwrap()
    }
}

pub fn vb(varmap: &VarMap) -> VarBuilder<'static> {
    VarBuilder::from_varmap(varmap, DType::F32, &Device::Cpu)
}

/// Every value of `t` as f32, flattened.
pub fn flat(t: &Tensor) -> Vec<f32> {
    t.to_dtype(DType::F32)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap()
}

pub fn max_abs_diff(a: &Tensor, b: &Tensor) -> f32 {
    assert_eq!(a.dims(), b.dims());
    (a - b)
        .unwrap()
        .abs()
        .unwrap()
        .flatten_all()
        .unwrap()
        .max(0)
        .unwrap()
        .to_scalar::<f32>()
        .unwrap()
}

pub fn sum_abs(t: &Tensor) -> f32 {
    t.abs()
        .unwrap()
        .sum_all()
        .unwrap()
        .to_scalar::<f32>()
        .unwrap()
}

/// Backpropagates `loss` and asserts every variable of `varmap` received a non-zero,
/// finite gradient. Returns the number of variables checked.
pub fn assert_every_var_has_grad(varmap: &VarMap, loss: &Tensor) -> usize {
    let grads = loss.backward().unwrap();
    let vars = varmap.data().lock().unwrap();
    let mut names: Vec<_> = vars.keys().cloned().collect();
    names.sort();
    assert!(!names.is_empty());
    for name in &names {
        let var = &vars[name];
        let g = grads
            .get(var.as_tensor())
            .unwrap_or_else(|| panic!("{name}: no gradient"));
        let s = sum_abs(g);
        assert!(s.is_finite() && s > 0.0, "{name}: gradient sum |g| = {s}");
    }
    names.len()
}

/// A random projection of `t` to a scalar (so that no parameter is annihilated by symmetry).
pub fn random_scalar(t: &Tensor, rng: &mut Rng) -> Tensor {
    let r = rng.tensor(t.dims());
    (t * r).unwrap().sum_all().unwrap()
}

pub fn param_count(varmap: &VarMap) -> usize {
    varmap
        .all_vars()
        .iter()
        .map(|v| v.as_tensor().elem_count())
        .sum()
}

/// Raw agent inputs `[B, N, T, 8]`, mask `[B, N, T]`, valid `[B, N]`, class `[B, N]`.
pub struct AgentInputs {
    pub agents: Tensor,
    pub mask: Tensor,
    pub valid: Tensor,
    pub class: Tensor,
}

/// Random agents, every agent real, every step observed except the first `missing` steps of
/// agent 1 (when N > 1).
pub fn random_agents(rng: &mut Rng, b: usize, n: usize, t: usize, missing: usize) -> AgentInputs {
    let agents = rng.tensor(&[b, n, t, 8]);
    let mut mask = vec![1f32; b * n * t];
    if n > 1 {
        for bi in 0..b {
            for s in 0..missing.min(t) {
                mask[(bi * n + 1) * t + s] = 0.0;
            }
        }
    }
    let class: Vec<u32> = (0..b * n).map(|i| (i % 4) as u32).collect();
    AgentInputs {
        agents,
        mask: Tensor::from_vec(mask, (b, n, t), &Device::Cpu).unwrap(),
        valid: Tensor::ones((b, n), DType::F32, &Device::Cpu).unwrap(),
        class: Tensor::from_vec(class, (b, n), &Device::Cpu).unwrap(),
    }
}

/// `inputs` with one padded agent appended (garbage features, mask 1, valid 0, class 3).
pub fn with_padded_agent(inputs: &AgentInputs, rng: &mut Rng) -> AgentInputs {
    let (b, _, t, f) = inputs.agents.dims4().unwrap();
    let junk = (rng.tensor(&[b, 1, t, f]) * 100.0).unwrap();
    AgentInputs {
        agents: Tensor::cat(&[&inputs.agents, &junk], 1).unwrap(),
        mask: Tensor::cat(
            &[
                &inputs.mask,
                &Tensor::ones((b, 1, t), DType::F32, &Device::Cpu).unwrap(),
            ],
            1,
        )
        .unwrap(),
        valid: Tensor::cat(
            &[
                &inputs.valid,
                &Tensor::zeros((b, 1), DType::F32, &Device::Cpu).unwrap(),
            ],
            1,
        )
        .unwrap(),
        class: Tensor::cat(
            &[
                &inputs.class,
                &Tensor::full(3u32, (b, 1), &Device::Cpu).unwrap(),
            ],
            1,
        )
        .unwrap(),
    }
}

/// Agent features, validity, positions and ids of a batch of synthetic scenes, for the
/// forming and pooling tests.
pub struct Scenes {
    /// `[B, N, d]` agent features `F_a`.
    pub fa: Tensor,
    /// `[B, N]` agent validity.
    pub valid: Tensor,
    /// `[B, N, 2]` current positions.
    pub pos: Tensor,
    /// `[B]` sample ids.
    pub ids: Vec<String>,
}

/// Scenes given as `(n_valid, n_pad, seed, id)`: `n_valid` real agents drawn from `seed`, then
/// padded agents with large garbage features and positions up to `N = max(n_min, n_valid +
/// n_pad over the scenes)`. The garbage comes from a separate stream that also depends on `N`,
/// so real agents are the same whatever the padding, and the padding differs with `N`.
pub fn scene_batch(specs: &[(usize, usize, u64, &str)], n_min: usize, d: usize) -> Scenes {
    let n = specs
        .iter()
        .map(|s| s.0 + s.1)
        .max()
        .unwrap_or(0)
        .max(n_min);
    let (mut fa, mut valid, mut pos, mut ids) = (vec![], vec![], vec![], vec![]);
    for &(nv, _, seed, id) in specs {
        let mut rng = Rng::new(seed);
        fa.extend(rng.vec(nv * d));
        pos.extend(rng.vec(nv * 2).into_iter().map(|p| p * 15.0));
        valid.extend(std::iter::repeat_n(1.0f32, nv));
        let mut junk = Rng::new(seed ^ 0xdead ^ n as u64);
        fa.extend(junk.vec((n - nv) * d).into_iter().map(|x| x * 100.0));
        pos.extend(junk.vec((n - nv) * 2).into_iter().map(|x| x * 500.0));
        valid.extend(std::iter::repeat_n(0.0f32, n - nv));
        ids.push(id.to_string());
    }
    let b = specs.len();
    Scenes {
        fa: Tensor::from_vec(fa, (b, n, d), &Device::Cpu).unwrap(),
        valid: Tensor::from_vec(valid, (b, n), &Device::Cpu).unwrap(),
        pos: Tensor::from_vec(pos, (b, n, 2), &Device::Cpu).unwrap(),
        ids,
    }
}

/// The configuration defaults of checkpoint format 1 (the model before issue 12: prototype `C`
/// scored by the sigmoid of the dot product, `Π_α` on `C`'s row, unbounded `β`, the mean
/// readout, the MLP vertex update, the offsets decoder, no size prior), which the tests of the
/// single layers were written against: `NestConfig::from_v1_json("{}")`.
pub fn v1_default() -> nest_model::NestConfig {
    nest_model::NestConfig::from_v1_json("{}").unwrap()
}

/// `cfg` with `C` of kind `mode`: its own variant when it is of that kind, else format 1's
/// parameters for it (the anchored kernel at `ANCHOR_SIGMA`, the prototypes scored by the
/// sigmoid of the dot product).
pub fn with_clustering(
    cfg: &nest_model::NestConfig,
    mode: nest_model::ClusteringMode,
) -> nest_model::NestConfig {
    use nest_model::{Clustering, ClusteringMode, ClusteringScore};
    let clustering = if cfg.clustering.mode() == mode {
        cfg.clustering
    } else {
        match mode {
            ClusteringMode::Anchored => Clustering::Anchored {
                sigma: nest_model::ANCHOR_SIGMA,
            },
            ClusteringMode::Prototypes => Clustering::Prototypes {
                score: ClusteringScore::SigmoidDot,
            },
        }
    };
    nest_model::NestConfig {
        clustering,
        ..cfg.clone()
    }
}
