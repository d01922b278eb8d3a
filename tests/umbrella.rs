//! The umbrella crate's re-exports work together: a batch of scenes formed with `Ω` and
//! pooled on candle tensors through `nest::hypergraph`, equal to the scenes pooled one by one.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use candle_core::{Device, Tensor};
use nest::hypergraph::tensor::TensorIncidence;
use nest::hypergraph::{Aggregation, Beta, EtaKey, Incidence, Omega, Shortcuts};

#[test]
fn batched_scenes_pool_like_single_scenes() {
    let dev = Device::Cpu;
    let (s, d) = (3, 4);
    let scenes: Vec<(usize, Vec<f32>)> = vec![
        (
            4,
            vec![0.9, 0.1, 0.3, 0.8, 0.2, 0.6, 0.1, 0.7, 0.9, 0.4, 0.4, 0.4],
        ),
        (2, vec![0.2, 0.9, 0.5, 0.1, 0.1, 0.95]),
    ];
    let formations: Vec<Incidence> = scenes
        .iter()
        .enumerate()
        .map(|(id, (n, c))| {
            let alpha = vec![0.5; *n];
            Omega::new(c, *n, s, &alpha, Beta::Shared(0.2))
                .shortcuts(Shortcuts::Seeded(EtaKey::new(5, id as u64)))
                .form()
                .unwrap()
                .hyperedges
        })
        .collect();
    let bd = Incidence::block_diagonal(&formations);
    let total = bd.incidence.n_vertices();
    let x = Tensor::arange(0f32, (total * d) as f32, &dev)
        .unwrap()
        .reshape((total, d))
        .unwrap();
    let joint = TensorIncidence::new(&bd.incidence, &dev).unwrap();
    let pooled = joint.vertex_to_edge(&x, Aggregation::Mean).unwrap();
    let back = joint.edge_to_vertex(&pooled, Aggregation::Sum).unwrap();
    for (p, h) in formations.iter().enumerate() {
        let (v0, v1) = (bd.vertex_offsets[p], bd.vertex_offsets[p + 1]);
        let single = TensorIncidence::new(h, &dev).unwrap();
        let xs = x.narrow(0, v0, v1 - v0).unwrap();
        let own = single
            .edge_to_vertex(
                &single.vertex_to_edge(&xs, Aggregation::Mean).unwrap(),
                Aggregation::Sum,
            )
            .unwrap();
        let part = back.narrow(0, v0, v1 - v0).unwrap();
        assert_eq!(
            part.to_vec2::<f32>().unwrap(),
            own.to_vec2::<f32>().unwrap()
        );
    }
}
