//! The nearest-neighbour baseline: samples built by nest-data from world tracks (so each
//! sample's target frame is derived from the data), a query equal to a training trajectory,
//! invariance to moving and turning the query's world (proptest), masks, and errors.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use candle_core::Device;
use nest_data::{
    AgentClass, Batch, Sample, SampleSpec, Scene, SceneIndex, SceneMeta, Split, Track,
};
use nest_eval::nearest::{NearestNeighbour, NearestNeighbourOptions};
use nest_eval::{EvalError, Predictor};
use proptest::prelude::*;

const TH: usize = 8;
const TF: usize = 12;
const RATE: f64 = 2.5;

fn spec() -> SampleSpec {
    SampleSpec {
        history: TH,
        future: TF,
        ..SampleSpec::eth_ucy()
    }
}

/// A world track of `TH + TF` frames: start `p0`, initial heading `theta`, speed `v` (m/s)
/// and turn rate `omega` (rad/s), then the rigid motion (rotation `phi` about the origin, then
/// translation `shift`).
fn track(
    id: &str,
    p0: [f64; 2],
    theta: f64,
    v: f64,
    omega: f64,
    phi: f64,
    shift: [f64; 2],
) -> Track {
    let dt = 1.0 / RATE;
    let (mut x, mut y, mut h) = (p0[0], p0[1], theta);
    let (mut xs, mut ys) = (Vec::new(), Vec::new());
    let (s, c) = phi.sin_cos();
    for _ in 0..TH + TF {
        xs.push(c * x - s * y + shift[0]);
        ys.push(s * x + c * y + shift[1]);
        x += v * dt * h.cos();
        y += v * dt * h.sin();
        h += omega * dt;
    }
    Track::from_positions(
        id,
        AgentClass::Vehicle,
        (0..(TH + TF) as i64).collect(),
        xs,
        ys,
    )
}

/// One sample per track (each alone in its scene), built by nest-data.
fn sample_of(track: Track, scene: &str) -> Sample {
    let index = SceneIndex::new(Scene {
        meta: SceneMeta {
            dataset: "hand".into(),
            split: Split::Train,
            scene_id: scene.into(),
            file: format!("{scene}.txt"),
            frame_rate: RATE,
        },
        tracks: vec![track],
        lanes: vec![],
    });
    let frames: Vec<i64> = (0..(TH + TF) as i64).collect();
    index.build(0, &frames, &spec()).unwrap()
}

/// Twelve training trajectories of distinct speeds and turn rates, scattered over the world.
fn training() -> Vec<Sample> {
    let mut out = Vec::new();
    for (i, v) in [2.0, 5.0, 9.0].iter().enumerate() {
        for (j, omega) in [-0.3, -0.05, 0.1, 0.35].iter().enumerate() {
            let n = i * 4 + j;
            let p0 = [100.0 * n as f64, -40.0 * n as f64];
            out.push(sample_of(
                track(
                    &format!("t{n}"),
                    p0,
                    0.7 * n as f64,
                    *v,
                    *omega,
                    0.0,
                    [0.0; 2],
                ),
                &format!("train{n:02}"),
            ));
        }
    }
    out
}

fn predict(nn: &NearestNeighbour, samples: &[Sample]) -> Vec<Vec<nest_eval::Mode>> {
    nn.predict(&Batch::collate(samples, &Device::Cpu).unwrap())
        .unwrap()
}

#[test]
fn a_training_trajectory_returns_its_own_future_first() {
    let train = training();
    let nn = NearestNeighbour::new(&train, NearestNeighbourOptions::default()).unwrap();
    assert_eq!(nn.report().kept, 12);
    assert_eq!(nn.steps(), (TH, TF));
    let query = &train[5];
    let modes = &predict(&nn, std::slice::from_ref(query))[0];
    assert_eq!(modes.len(), 6);
    let gt = query.future_world();
    for (p, g) in modes[0].xy.iter().zip(&gt) {
        let g = g.unwrap();
        assert!((p[0] - g[0]).abs() < 1e-9 && (p[1] - g[1]).abs() < 1e-9);
    }
    // Nearest first, probabilities strictly decreasing here (distinct distances), summing to 1.
    assert!(modes.windows(2).all(|w| w[0].prob > w[1].prob));
    let total: f64 = modes.iter().map(|m| m.prob).sum();
    assert!((total - 1.0).abs() < 1e-12);
    let n = nn.neighbours(&observed(query)).unwrap();
    assert_eq!(n.nearest[0].id, query.id);
    assert_eq!(n.nearest[0].distance, 0.0);
    assert_eq!(n.incomparable, 0);
    // Softmax of -d / 1 m: p_1 / p_0 = exp(-(d_1 - d_0)).
    let ratio = modes[1].prob / modes[0].prob;
    assert!((ratio - (-n.nearest[1].distance).exp()).abs() < 1e-12);
}

fn observed(s: &Sample) -> Vec<Option<[f64; 2]>> {
    let t = s.target();
    t.features
        .iter()
        .zip(&t.mask)
        .map(|(f, &m)| m.then(|| [f64::from(f[0]), f64::from(f[1])]))
        .collect()
}

#[test]
fn fewer_training_trajectories_than_k_give_fewer_modes() {
    let train = training();
    let nn = NearestNeighbour::new(&train[..3], NearestNeighbourOptions::default()).unwrap();
    let modes = &predict(&nn, &train[3..4])[0];
    assert_eq!(modes.len(), 3);
    assert!(modes.iter().all(|m| m.xy.len() == TF));
}

#[test]
fn ties_are_broken_by_training_sample_id() {
    let train = training();
    // The same trajectory three times under different ids, given in reverse id order.
    let mut copies = Vec::new();
    for id in ["c", "b", "a"] {
        let mut s = train[0].clone();
        s.id = id.into();
        copies.push(s);
    }
    let nn = NearestNeighbour::new(
        &copies,
        NearestNeighbourOptions {
            k: 2,
            temperature: 1.0,
        },
    )
    .unwrap();
    let n = nn.neighbours(&observed(&train[4])).unwrap();
    let ids: Vec<&str> = n.nearest.iter().map(|m| m.id.as_str()).collect();
    assert_eq!(ids, ["a", "b"]);
    assert_eq!(n.nearest[0].distance, n.nearest[1].distance);
}

#[test]
fn masked_steps_and_futures_are_counted_not_dropped_silently() {
    let mut train = training();
    train[1].future_mask[3] = false;
    train[2].future_mask[TF - 1] = false;
    let all = NearestNeighbourOptions {
        k: 12,
        temperature: 1.0,
    };
    let nn = NearestNeighbour::new(&train, all).unwrap();
    let r = nn.report();
    assert_eq!((r.samples, r.kept, r.masked_future), (12, 10, 2));
    // A query masked everywhere but at steps 0 and TH - 1: the mean over those two steps.
    let mut q = observed(&train[7]);
    for p in q.iter_mut().take(TH - 1).skip(1) {
        *p = None;
    }
    let n = nn.neighbours(&q).unwrap();
    let o = observed(&train[0]);
    let expected = 0.5 * {
        let (a, b) = (q[0].unwrap(), o[0].unwrap());
        (a[0] - b[0]).hypot(a[1] - b[1])
    };
    assert_eq!(n.nearest.len(), 10);
    assert!(
        n.nearest
            .iter()
            .all(|m| m.id != train[1].id && m.id != train[2].id)
    );
    let d0 = n
        .nearest
        .iter()
        .find(|m| m.id == train[0].id)
        .unwrap()
        .distance;
    assert!((d0 - expected).abs() < 1e-12, "{d0} vs {expected}");
    assert_eq!(n.nearest[0].id, train[7].id);
    // A training trajectory masked where the query is valid is incomparable.
    let mut sparse = train[3].clone();
    sparse.id = "sparse".into();
    for m in sparse.agents[0].mask.iter_mut().take(TH - 1) {
        *m = false;
    }
    sparse.agents[0].mask[TH - 1] = false;
    let nn = NearestNeighbour::new(
        &[train[0].clone(), sparse],
        NearestNeighbourOptions::default(),
    )
    .unwrap();
    let n = nn.neighbours(&observed(&train[5])).unwrap();
    assert_eq!(n.incomparable, 1);
    assert_eq!(n.nearest.len(), 1);
}

#[test]
fn errors_are_eval_errors() {
    let train = training();
    let opts = NearestNeighbourOptions::default();
    assert!(matches!(
        NearestNeighbour::new(&[], opts),
        Err(EvalError::Config(_))
    ));
    let k0 = NearestNeighbourOptions { k: 0, ..opts };
    assert!(matches!(
        NearestNeighbour::new(&train, k0),
        Err(EvalError::Config(_))
    ));
    for t in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let bad = NearestNeighbourOptions {
            temperature: t,
            ..opts
        };
        assert!(matches!(
            NearestNeighbour::new(&train, bad),
            Err(EvalError::Config(_))
        ));
    }
    let mut masked = train[0].clone();
    masked.future_mask[0] = false;
    let e = NearestNeighbour::new(&[masked], opts).unwrap_err();
    assert!(e.to_string().contains("masked future"), "{e}");
    let mut short = train[1].clone();
    short.future.pop();
    short.future_mask.pop();
    assert!(matches!(
        NearestNeighbour::new(&[train[0].clone(), short.clone()], opts),
        Err(EvalError::Shape(_))
    ));
    // A batch of another horizon is a shape error, not a panic.
    let nn = NearestNeighbour::new(&train, opts).unwrap();
    let batch = Batch::collate(&[short], &Device::Cpu).unwrap();
    assert!(matches!(nn.predict(&batch), Err(EvalError::Shape(_))));
    assert!(matches!(
        nn.neighbours(&[None; TH]),
        Err(EvalError::History(_))
    ));
    assert!(matches!(
        nn.neighbours(&[Some([0.0, 0.0])]),
        Err(EvalError::Shape(_))
    ));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, rng_seed: proptest::test_runner::RngSeed::Fixed(7), ..ProptestConfig::default() })]

    /// Moving and turning the query's world moves and turns its prediction alike: the same
    /// neighbours at the same distances, and world futures `g(p)`.
    #[test]
    fn invariant_to_translating_and_rotating_the_query(
        v in 1.0f64..10.0,
        omega in -0.4f64..0.4,
        theta in -3.1f64..3.1,
        phi in -3.1f64..3.1,
        sx in -500.0f64..500.0,
        sy in -500.0f64..500.0,
    ) {
        let train = training();
        let nn = NearestNeighbour::new(&train, NearestNeighbourOptions::default()).unwrap();
        let base = sample_of(track("q", [3.0, -2.0], theta, v, omega, 0.0, [0.0; 2]), "q");
        let moved = sample_of(track("q", [3.0, -2.0], theta, v, omega, phi, [sx, sy]), "q");
        let (a, b) = (nn.neighbours(&observed(&base)).unwrap(), nn.neighbours(&observed(&moved)).unwrap());
        prop_assert_eq!(a.nearest.len(), b.nearest.len());
        let mut separated = true;
        for (x, y) in a.nearest.iter().zip(&b.nearest) {
            prop_assert!((x.distance - y.distance).abs() < 1e-4, "{} vs {}", x.distance, y.distance);
        }
        for w in a.nearest.windows(2) {
            separated &= w[1].distance - w[0].distance > 1e-3;
        }
        if separated {
            let ids = |n: &nest_eval::nearest::Neighbours| n.nearest.iter().map(|m| m.id.clone()).collect::<Vec<_>>();
            prop_assert_eq!(ids(&a), ids(&b));
            let (pa, pb) = (&predict(&nn, &[base])[0], &predict(&nn, &[moved])[0]);
            let (s, c) = phi.sin_cos();
            for (ma, mb) in pa.iter().zip(pb) {
                prop_assert_eq!(ma.xy.len(), TF);
                prop_assert!((ma.prob - mb.prob).abs() < 1e-3);
                for (p, q) in ma.xy.iter().zip(&mb.xy) {
                    let g = [c * p[0] - s * p[1] + sx, s * p[0] + c * p[1] + sy];
                    prop_assert!((g[0] - q[0]).abs() < 1e-3 && (g[1] - q[1]).abs() < 1e-3, "{g:?} vs {q:?}");
                }
            }
        }
    }
}
