//! Helpers shared by the workspace's integration tests that load shipped checkpoints.

#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use nest::model::{Checkpoint, FastNest, NestModel};

/// The workspace root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The checkpoint at `path` as the candle model and its inference fast path.
pub fn load(path: &Path) -> (NestModel, FastNest) {
    let ckpt = Checkpoint::read(path, &Device::Cpu).unwrap();
    (
        model_in(&ckpt, DType::F32),
        FastNest::from_checkpoint(&ckpt).unwrap(),
    )
}

/// The candle model of `ckpt` with its variables in `dtype`.
fn model_in(ckpt: &Checkpoint, dtype: DType) -> NestModel {
    let varmap = VarMap::new();
    let model = NestModel::new(
        &ckpt.config,
        VarBuilder::from_varmap(&varmap, dtype, &Device::Cpu),
    )
    .unwrap();
    ckpt.load_into(&varmap).unwrap();
    model
}

/// A tensor's values as a flat f32 vector.
pub fn host(t: &Tensor) -> Vec<f32> {
    t.to_dtype(DType::F32)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap()
}

/// One field of every sample's fast-path hypergraph, concatenated (`[B, N, s]` or `[B, N]`).
pub fn gather<T: Copy>(
    graphs: &[nest::model::FastHypergraph],
    field: impl Fn(&nest::model::FastHypergraph) -> &[T],
) -> Vec<T> {
    graphs
        .iter()
        .flat_map(|g| field(g).iter().copied())
        .collect()
}
