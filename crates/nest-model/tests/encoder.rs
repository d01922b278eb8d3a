//! `AgentEncoder`: shapes, PyTorch-style parameter names, padding invariance (padded agents,
//! masked steps), exact zeros for padded agents, gradients to every parameter.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use candle_core::{DType, Device, Tensor};
use candle_nn::VarMap;
use common::{
    AgentInputs, Rng, assert_every_var_has_grad, max_abs_diff, random_agents, random_scalar, vb,
    with_padded_agent,
};
use nest_model::{AgentEncoder, ModelError, NestConfig, target_feature};

fn cfg() -> NestConfig {
    NestConfig {
        hidden: 16,
        heads: 2,
        encoder_layers: 2,
        ffn_hidden: 24,
        t_h: 6,
        ..common::v1_default()
    }
}

fn run(enc: &AgentEncoder, x: &AgentInputs) -> Tensor {
    enc.forward(&x.agents, &x.mask, &x.valid, &x.class).unwrap()
}

#[test]
fn output_shape_and_parameter_names() {
    let varmap = VarMap::new();
    let enc = AgentEncoder::new(&cfg(), vb(&varmap)).unwrap();
    let mut rng = Rng::new(1);
    let x = random_agents(&mut rng, 3, 5, 6, 2);
    let f = run(&enc, &x);
    assert_eq!(f.dims(), &[3, 5, 16]);
    assert_eq!(target_feature(&f).unwrap().dims(), &[3, 16]);

    let vars = varmap.data().lock().unwrap();
    let shape = |n: &str| vars.get(n).map(|v| v.dims().to_vec());
    assert_eq!(shape("input_proj.weight"), Some(vec![16, 8]));
    assert_eq!(shape("pos_embedding.weight"), Some(vec![6, 16]));
    assert_eq!(shape("class_embedding.weight"), Some(vec![4, 16]));
    for l in 0..2 {
        let p = |s: &str| format!("layers.{l}.{s}");
        assert_eq!(shape(&p("self_attn.in_proj_weight")), Some(vec![48, 16]));
        assert_eq!(shape(&p("self_attn.in_proj_bias")), Some(vec![48]));
        assert_eq!(shape(&p("self_attn.out_proj.weight")), Some(vec![16, 16]));
        assert_eq!(shape(&p("linear1.weight")), Some(vec![24, 16]));
        assert_eq!(shape(&p("linear2.weight")), Some(vec![16, 24]));
        assert_eq!(shape(&p("norm1.weight")), Some(vec![16]));
        assert_eq!(shape(&p("norm2.bias")), Some(vec![16]));
    }
    // input_proj (2) + two embeddings + 12 per layer (attention 4, linears 4, norms 4).
    assert_eq!(vars.len(), 4 + 2 * 12);
}

#[test]
fn padded_agents_are_exact_zeros_and_change_nothing() {
    let varmap = VarMap::new();
    let enc = AgentEncoder::new(&cfg(), vb(&varmap)).unwrap();
    let mut rng = Rng::new(2);
    let x = random_agents(&mut rng, 2, 3, 6, 2);
    let base = run(&enc, &x);
    let padded = with_padded_agent(&x, &mut rng);
    let out = run(&enc, &padded);
    assert_eq!(out.dims(), &[2, 4, 16]);
    let pad_rows = out.narrow(1, 3, 1).unwrap();
    assert_eq!(common::sum_abs(&pad_rows), 0.0);
    assert!(max_abs_diff(&out.narrow(1, 0, 3).unwrap(), &base) < 1e-6);
}

#[test]
fn values_at_masked_steps_change_nothing() {
    let varmap = VarMap::new();
    let enc = AgentEncoder::new(&cfg(), vb(&varmap)).unwrap();
    let mut rng = Rng::new(3);
    let x = random_agents(&mut rng, 2, 3, 6, 3);
    let base = run(&enc, &x);
    let keep = x
        .mask
        .unsqueeze(3)
        .unwrap()
        .broadcast_as(x.agents.shape())
        .unwrap()
        .gt(0.5)
        .unwrap();
    let junk = (rng.tensor(x.agents.dims()) * 1e4).unwrap();
    let nan = Tensor::full(f32::NAN, x.agents.shape(), &Device::Cpu).unwrap();
    for replacement in [junk, nan] {
        let changed = AgentInputs {
            agents: keep.where_cond(&x.agents, &replacement).unwrap(),
            mask: x.mask.clone(),
            valid: x.valid.clone(),
            class: x.class.clone(),
        };
        let out = run(&enc, &changed);
        assert!(
            max_abs_diff(&out, &base) < 1e-6,
            "{}",
            max_abs_diff(&out, &base)
        );
    }
    // The masked steps really are masked: changing an observed step does change the output.
    let bump = (x.agents.clone() + 0.5).unwrap();
    let changed = AgentInputs {
        agents: keep.where_cond(&bump, &x.agents).unwrap(),
        mask: x.mask.clone(),
        valid: x.valid.clone(),
        class: x.class.clone(),
    };
    assert!(max_abs_diff(&run(&enc, &changed), &base) > 1e-3);
}

#[test]
fn an_agent_without_observed_steps_is_zero_and_finite() {
    let varmap = VarMap::new();
    let enc = AgentEncoder::new(&cfg(), vb(&varmap)).unwrap();
    let mut rng = Rng::new(4);
    let x = random_agents(&mut rng, 1, 2, 6, 6); // agent 1 has every step missing
    let out = run(&enc, &x);
    assert_eq!(common::sum_abs(&out.narrow(1, 1, 1).unwrap()), 0.0);
    assert!(common::sum_abs(&out.narrow(1, 0, 1).unwrap()) > 0.0);
}

#[test]
fn the_class_embedding_matters() {
    let varmap = VarMap::new();
    let enc = AgentEncoder::new(&cfg(), vb(&varmap)).unwrap();
    let mut rng = Rng::new(5);
    let x = random_agents(&mut rng, 1, 2, 6, 0);
    let other = AgentInputs {
        class: Tensor::new(&[[2u32, 2]], &Device::Cpu).unwrap(),
        agents: x.agents.clone(),
        mask: x.mask.clone(),
        valid: x.valid.clone(),
    };
    assert!(max_abs_diff(&run(&enc, &x), &run(&enc, &other)) > 1e-3);
}

#[test]
fn gradients_reach_every_parameter() {
    let varmap = VarMap::new();
    let enc = AgentEncoder::new(&cfg(), vb(&varmap)).unwrap();
    let mut rng = Rng::new(6);
    let x = random_agents(&mut rng, 2, 4, 6, 2);
    let f = run(&enc, &x);
    let n = assert_every_var_has_grad(&varmap, &random_scalar(&f, &mut rng));
    assert_eq!(n, 28);
}

#[test]
fn wrong_history_length_is_a_shape_error() {
    let varmap = VarMap::new();
    let enc = AgentEncoder::new(&cfg(), vb(&varmap)).unwrap();
    let agents = Tensor::zeros((1, 2, 5, 8), DType::F32, &Device::Cpu).unwrap();
    let mask = Tensor::ones((1, 2, 5), DType::F32, &Device::Cpu).unwrap();
    let valid = Tensor::ones((1, 2), DType::F32, &Device::Cpu).unwrap();
    let class = Tensor::zeros((1, 2), DType::U32, &Device::Cpu).unwrap();
    match enc.forward(&agents, &mask, &valid, &class) {
        Err(ModelError::Shape {
            what: "agents",
            expected,
            got,
        }) => {
            assert!(expected.contains("t_h=6"), "{expected}");
            assert_eq!(got, vec![1, 2, 5, 8]);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn nuscenes_preset_parameter_count() {
    // d = 64, ffn 128, 2 layers: input_proj 8·64 + 64, embeddings (5 + 4)·64, and per layer
    // attention 4·64² + 4·64, linear1 64·128 + 128, linear2 128·64 + 64, norms 4·64.
    let varmap = VarMap::new();
    let _ = AgentEncoder::new(&NestConfig::nuscenes(), vb(&varmap)).unwrap();
    let per_layer = 4 * 64 * 64 + 4 * 64 + (64 * 128 + 128) + (128 * 64 + 64) + 4 * 64;
    assert_eq!(
        common::param_count(&varmap),
        (8 * 64 + 64) + 9 * 64 + 2 * per_layer
    );
}

#[test]
fn masked_steps_are_not_attended_to() {
    // Agent 1 misses steps 0..3: nothing about those steps, not even their positional
    // embedding, may reach its feature. Agent 0 observes step 0 and must change.
    let varmap = VarMap::new();
    let enc = AgentEncoder::new(&cfg(), vb(&varmap)).unwrap();
    let mut rng = Rng::new(7);
    let x = random_agents(&mut rng, 1, 2, 6, 3);
    let base = run(&enc, &x);
    {
        let vars = varmap.data().lock().unwrap();
        let pos = &vars["pos_embedding.weight"];
        let mut rows = pos.as_tensor().to_vec2::<f32>().unwrap();
        for r in rows.iter_mut().take(3) {
            for v in r.iter_mut() {
                *v += 5.0 * rng.uniform();
            }
        }
        pos.set(&Tensor::new(rows, &Device::Cpu).unwrap()).unwrap();
    }
    let out = run(&enc, &x);
    let agent = |t: &Tensor, a: usize| t.narrow(1, a, 1).unwrap();
    assert!(max_abs_diff(&agent(&out, 1), &agent(&base, 1)) < 1e-6);
    assert!(max_abs_diff(&agent(&out, 0), &agent(&base, 0)) > 1e-3);
}
