//! The relative readout (`Readout::TargetRelative`): who the target reads (the agents sharing
//! a hyperedge with it, checked against the memberships by brute force); agents outside its
//! hyperedges change nothing, bit for bit; a target alone in the scene reads its own row, the
//! closed form `F_i = V_0 + W_o (W_v (F_a,0 + G(0)) + b_v) + b_o` of attention over one key,
//! computed here from the weights.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use candle_core::{DType, Device, Tensor};
use candle_nn::VarMap;
use common::{Rng, flat, scene_batch};
use nest_model::readout::co_members;
use nest_model::{
    ClusteringMode, Hypergraph, HypergraphForming, NestConfig, Readout, RelativeReadout, Sampling,
    seeded_var_builder,
};

/// The seed of the forming layer's weights: the memberships, and so who is a co-member of
/// the target, depend on them (candle's own initialisation is not seeded, which made
/// `agents_outside_the_targets_hyperedges_change_nothing` fail on draws where sample 0 had no
/// co-member).
const FORMING_SEED: u64 = 1;

/// The readout's weights, seeded.
fn seeded(varmap: &VarMap) -> candle_nn::VarBuilder<'static> {
    seeded_var_builder(varmap, 2, DType::F32, &Device::Cpu)
}

fn cfg() -> NestConfig {
    NestConfig {
        hidden: 16,
        heads: 2,
        hyperedges: 4,
        readout: Readout::TargetRelative,
        ..NestConfig::eth_ucy()
    }
}

/// A batch whose agents' current step (of 3) holds `pos` and a velocity drawn from `seed`.
fn batch_with(pos: &Tensor, valid: &Tensor, ids: &[String], seed: u64) -> nest_data::Batch {
    let (b, n, _) = pos.dims3().unwrap();
    let mut rng = Rng::new(seed);
    let older = rng.tensor(&[b, n, 2, 8]);
    let rest = rng.tensor(&[b, n, 1, 6]);
    let last = Tensor::cat(&[&pos.unsqueeze(2).unwrap(), &rest], 3).unwrap();
    let zeros = |shape: &[usize]| Tensor::zeros(shape, DType::F32, &Device::Cpu).unwrap();
    nest_data::Batch {
        agents: Tensor::cat(&[&older, &last], 2).unwrap(),
        agent_mask: zeros(&[b, n, 3]),
        agent_valid: valid.clone(),
        agent_class: Tensor::zeros((b, n), DType::U32, &Device::Cpu).unwrap(),
        lanes: None,
        lane_valid: None,
        future: zeros(&[b, 12, 2]),
        future_mask: zeros(&[b, 12]),
        sample_ids: ids.to_vec(),
        agent_ids: Vec::new(),
        transforms: Vec::new(),
        dt: 0.5,
    }
}

fn graph(
    cfg: &NestConfig,
    fa: &Tensor,
    valid: &Tensor,
    pos: &Tensor,
    ids: &[String],
) -> Hypergraph {
    let varmap = VarMap::new();
    let f = HypergraphForming::new(
        &common::with_clustering(cfg, ClusteringMode::Anchored),
        seeded_var_builder(&varmap, FORMING_SEED, DType::F32, &Device::Cpu),
    )
    .unwrap();
    f.forward(fa, valid, pos, ids, Sampling::Eval { seed: 3 })
        .unwrap()
}

#[test]
fn co_members_are_the_agents_sharing_a_hyperedge_with_the_target() {
    let cfg = cfg();
    let s = scene_batch(
        &[(7, 1, 1, "a"), (5, 3, 2, "b"), (1, 7, 3, "c")],
        0,
        cfg.hidden,
    );
    let g = graph(&cfg, &s.fa, &s.valid, &s.pos, &s.ids);
    let co = co_members(&g);
    let (b, n) = (g.batch, g.agents);
    let mut shared_any = false;
    for bi in 0..b {
        let e = g.sample_entries(bi).unwrap();
        for i in 0..n {
            let shares = (0..cfg.hyperedges).any(|j| e.contains(&(0, j)) && e.contains(&(i, j)));
            let want = i == 0 || shares;
            shared_any |= i > 0 && shares;
            assert_eq!(co[bi * n + i] == 1.0, want, "sample {bi}, agent {i}");
        }
    }
    assert!(shared_any, "the scenes should give the target co-members");
}

#[test]
fn agents_outside_the_targets_hyperedges_change_nothing() {
    let cfg = cfg();
    let varmap = VarMap::new();
    let readout = RelativeReadout::new(&cfg, seeded(&varmap).pp("relative")).unwrap();
    let s = scene_batch(&[(8, 0, 11, "a"), (6, 2, 12, "b")], 0, cfg.hidden);
    let g = graph(&cfg, &s.fa, &s.valid, &s.pos, &s.ids);
    let co = co_members(&g);
    let (b, n, d) = s.fa.dims3().unwrap();
    let batch = batch_with(&s.pos, &s.valid, &s.ids, 5);
    let v0 = Rng::new(9).tensor(&[b, d]);
    let base = flat(&readout.forward(&v0, &s.fa, &batch, &g).unwrap());
    // Every agent outside `co` gets other features and another position and velocity.
    let outside: Vec<bool> = co.iter().map(|&c| c == 0.0).collect();
    assert!(
        outside.iter().any(|&o| o),
        "the scenes should have agents outside"
    );
    let mut fa = flat(&s.fa);
    let mut agents = flat(&batch.agents);
    let th = batch.agents.dim(2).unwrap();
    for (k, &out) in outside.iter().enumerate() {
        if out {
            for x in &mut fa[k * d..(k + 1) * d] {
                *x = -3.0 * *x + 1.0;
            }
            for x in &mut agents[((k * th) + th - 1) * 8..((k * th) + th - 1) * 8 + 4] {
                *x += 7.5;
            }
        }
    }
    let fa2 = Tensor::from_vec(fa, (b, n, d), &Device::Cpu).unwrap();
    let mut batch2 = batch.clone();
    batch2.agents = Tensor::from_vec(agents, batch.agents.dims(), &Device::Cpu).unwrap();
    let moved = flat(&readout.forward(&v0, &fa2, &batch2, &g).unwrap());
    assert_eq!(base, moved);
    // A co-member's position does change it.
    let member = (1..n)
        .find(|&i| co[i] == 1.0)
        .expect("sample 0 has a co-member");
    let mut agents = flat(&batch.agents);
    agents[((member * th) + th - 1) * 8] += 7.5;
    let mut batch3 = batch.clone();
    batch3.agents = Tensor::from_vec(agents, batch.agents.dims(), &Device::Cpu).unwrap();
    let shifted = flat(&readout.forward(&v0, &s.fa, &batch3, &g).unwrap());
    assert!(
        base[..d]
            .iter()
            .zip(&shifted[..d])
            .any(|(a, b)| (a - b).abs() > 1e-6),
        "moving a co-member must change the target's F_i"
    );
    assert_eq!(base[d..], shifted[d..], "sample 1 is untouched");
}

#[test]
fn a_target_alone_reads_its_own_row() {
    let cfg = cfg();
    let varmap = VarMap::new();
    let readout = RelativeReadout::new(&cfg, seeded(&varmap).pp("relative")).unwrap();
    let s = scene_batch(&[(1, 2, 21, "alone")], 0, cfg.hidden);
    let g = graph(&cfg, &s.fa, &s.valid, &s.pos, &s.ids);
    let batch = batch_with(&s.pos, &s.valid, &s.ids, 6);
    let d = cfg.hidden;
    let v0 = Rng::new(4).tensor(&[1, d]);
    let got = flat(&readout.forward(&v0, &s.fa, &batch, &g).unwrap());
    let w = |name: &str| flat(varmap.data().lock().unwrap()[name].as_tensor());
    let b1 = w("relative.geometry.0.bias");
    let (w2, b2) = (
        w("relative.geometry.2.weight"),
        w("relative.geometry.2.bias"),
    );
    let (wi, bi) = (
        w("relative.attn.in_proj_weight"),
        w("relative.attn.in_proj_bias"),
    );
    let (wo, bo) = (
        w("relative.attn.out_proj.weight"),
        w("relative.attn.out_proj.bias"),
    );
    let matvec = |m: &[f32], x: &[f64], rows: usize, offset: usize| -> Vec<f64> {
        (0..rows)
            .map(|r| {
                (0..x.len())
                    .map(|c| f64::from(m[(offset + r) * x.len() + c]) * x[c])
                    .sum::<f64>()
            })
            .collect()
    };
    // G(0) = W2 relu(W1 · 0 + b1) + b2.
    let h: Vec<f64> = b1.iter().map(|&x| f64::from(x.max(0.0))).collect();
    let g0: Vec<f64> = matvec(&w2, &h, d, 0)
        .iter()
        .zip(&b2)
        .map(|(a, &b)| a + f64::from(b))
        .collect();
    let fa = flat(&s.fa);
    let key: Vec<f64> = (0..d).map(|c| f64::from(fa[c]) + g0[c]).collect();
    // One key: every head's attention weight is 1, so the output is the value projection
    // (rows 2d..3d of in_proj) of that key, through out_proj.
    let value: Vec<f64> = matvec(&wi, &key, d, 2 * d)
        .iter()
        .zip(&bi[2 * d..])
        .map(|(a, &b)| a + f64::from(b))
        .collect();
    let out: Vec<f64> = matvec(&wo, &value, d, 0)
        .iter()
        .zip(&bo)
        .map(|(a, &b)| a + f64::from(b))
        .collect();
    let v0 = flat(&v0);
    for c in 0..d {
        let want = f64::from(v0[c]) + out[c];
        assert!(
            (f64::from(got[c]) - want).abs() < 1e-5,
            "F_i[{c}] = {}, want {want}",
            got[c]
        );
    }
}
