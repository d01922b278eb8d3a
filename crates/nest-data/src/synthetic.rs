//! Synthetic pedestrian crowds of any size, for benchmarks and tests that need scenes larger
//! than any bundled recording (the forward pass against the number of agents `n`). Not a
//! dataset: nothing here is used for training or for a reported metric.
//!
//! A crowd of `n` pedestrians over `steps` frames on ETH/UCY's frame counter (step 10 at
//! 25 frames per second, i.e. 2.5 Hz): track 0 starts at the origin, the others uniformly in a
//! square of side `sqrt(n / CROWD_DENSITY)` metres centred on it (a constant density), each
//! walking at 0.8–1.6 m/s in a random direction with a random turn of at most 0.1 rad per step.
//! Every track is annotated at every frame. Deterministic in `(n, seed)`.
//!
//! # Shapes
//! [`crowd_scene`]: `n` tracks × `steps` frames; [`crowd_samples`]: one sample per target,
//! each with `n` agents (`[n, history, 8]`) and `[future, 2]`.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::Result;
use crate::{AgentClass, Sample, SampleSpec, Scene, SceneIndex, SceneMeta, Split, Track};

/// Pedestrians per square metre of a [`crowd_scene`].
pub const CROWD_DENSITY: f64 = 0.05;

/// Seconds per step (2.5 Hz).
const DT: f64 = 0.4;

/// The crowd of `n` pedestrians over `steps` frames (see the module docs).
pub fn crowd_scene(n: usize, steps: usize, seed: u64) -> Scene {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ (n as u64).wrapping_mul(0x9e37_79b9));
    let side = (n as f64 / CROWD_DENSITY).sqrt();
    let frames: Vec<i64> = (0..steps as i64).map(|t| t * 10).collect();
    let tracks = (0..n)
        .map(|a| {
            let (mut x, mut y) = if a == 0 {
                (0.0, 0.0)
            } else {
                (
                    rng.random_range(-0.5..0.5) * side,
                    rng.random_range(-0.5..0.5) * side,
                )
            };
            let speed: f64 = rng.random_range(0.8..1.6);
            let mut heading: f64 = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
            let (mut xs, mut ys) = (Vec::with_capacity(steps), Vec::with_capacity(steps));
            for _ in 0..steps {
                xs.push(x);
                ys.push(y);
                heading += rng.random_range(-0.1..0.1);
                x += speed * DT * heading.cos();
                y += speed * DT * heading.sin();
            }
            Track::from_positions(
                format!("p{a}"),
                AgentClass::Pedestrian,
                frames.clone(),
                xs,
                ys,
            )
        })
        .collect();
    Scene {
        meta: SceneMeta {
            dataset: "synthetic".into(),
            split: Split::Test,
            scene_id: format!("synthetic-{n}"),
            file: "synthetic".into(),
            frame_rate: crate::eth_ucy::FRAME_RATE,
        },
        tracks,
        lanes: Vec::new(),
    }
}

/// The samples of the tracks `targets` of a [`crowd_scene`] of `n` pedestrians over
/// `history + future` frames, every other pedestrian a neighbour (`max_agents = n`, unlimited
/// range, no lanes).
///
/// # Errors
/// As [`SceneIndex::build`] (for example a target index `>= n`).
pub fn crowd_samples(
    n: usize,
    targets: std::ops::Range<usize>,
    history: usize,
    future: usize,
    seed: u64,
) -> Result<Vec<Sample>> {
    let steps = history + future;
    let index = SceneIndex::new(crowd_scene(n, steps, seed));
    let spec = SampleSpec {
        history,
        future,
        rate_hz: 2.5,
        range_m: 1e9,
        max_agents: n,
        max_lanes: 0,
        lane_points: 0,
        lane_extent: None,
        kinematics: crate::spec::Kinematics::Recorded,
    };
    let frames: Vec<i64> = (0..steps as i64).map(|t| t * 10).collect();
    targets.map(|t| index.build(t, &frames, &spec)).collect()
}
