//! Forward time of the agent encoder (nuScenes preset, `B = 1`, `N = 12` agents, the paper's
//! inference-time setting) and of encoder + predictor.

// criterion's macros generate undocumented public items.
#![allow(missing_docs)]

use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use criterion::{Criterion, criterion_group, criterion_main};
use nest_model::{AgentEncoder, MultiModalPredictor, NestConfig, target_feature};

fn bench(c: &mut Criterion) {
    let Ok(()) = run(c) else {
        eprintln!("encoder bench: setup failed");
        return;
    };
}

fn run(c: &mut Criterion) -> nest_model::Result<()> {
    let cfg = NestConfig::nuscenes();
    let dev = Device::Cpu;
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &dev);
    let encoder = AgentEncoder::new(&cfg, vb.pp("agent_encoder"))?;
    let predictor = MultiModalPredictor::new(&cfg, vb.pp("predictor"))?;
    let (b, n, th) = (1, 12, cfg.t_h);
    let agents = Tensor::randn(0f32, 1.0, (b, n, th, 8), &dev)?;
    let mask = Tensor::ones((b, n, th), DType::F32, &dev)?;
    let valid = Tensor::ones((b, n), DType::F32, &dev)?;
    let class = Tensor::zeros((b, n), DType::U32, &dev)?;
    c.bench_function("agent_encoder nuscenes B=1 N=12", |bench| {
        bench.iter(|| {
            let out = encoder.forward(&agents, &mask, &valid, &class);
            // Synchronise (a no-op on CPU) before the clock stops.
            let _ = dev.synchronize();
            out
        })
    });
    c.bench_function("encoder+predictor nuscenes B=1 N=12 K=10", |bench| {
        bench.iter(|| -> nest_model::Result<_> {
            let fa = encoder.forward(&agents, &mask, &valid, &class)?;
            let f0 = target_feature(&fa)?;
            let p = predictor.forward(&f0, &f0);
            let _ = dev.synchronize();
            p
        })
    });
    Ok(())
}

criterion_group!(benches, bench);
criterion_main!(benches);
