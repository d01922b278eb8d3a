//! The scene figure on a hand-built sample: a target and three neighbours in a frame rotated
//! by 90°, four modes (one dead generator, one implausible), and a hypergraph whose groups,
//! merges and shortcut flags are known by construction.

use std::f64::consts::FRAC_PI_2;

use approx::assert_abs_diff_eq;
use nest_data::sample::AGENT_FEATURES;
use nest_data::{AgentClass, AgentHistory, Frame2, LaneSample, Sample, Split};
use nest_eval::hypergraph::Hyperedge;
use nest_eval::predictor::record;
use nest_eval::scene::{
    FigureFormat, SceneFigure, SceneFrame, SceneOptions, convex_hull, write_figure,
};
use nest_eval::{EvalError, Mode, PredictionRecord, SampleHypergraph};

fn agent(id: &str, steps: &[Option<[f32; 2]>]) -> AgentHistory {
    AgentHistory {
        id: id.into(),
        class: AgentClass::Pedestrian,
        features: steps
            .iter()
            .map(|p| {
                let mut f = [0.0f32; AGENT_FEATURES];
                if let Some(p) = p {
                    f[0] = p[0];
                    f[1] = p[1];
                }
                f
            })
            .collect(),
        mask: steps.iter().map(Option::is_some).collect(),
    }
}

/// Target frame: origin (10, 5), heading 90°, so local `(x, y)` is world `(10 − y, 5 + x)`
/// (positions are stored as f32, hence the 1e-6 tolerance).
fn sample() -> Sample {
    Sample {
        id: "scene/100/t".into(),
        dataset: "hand".into(),
        scene_id: "scene".into(),
        file: "scene.txt".into(),
        split: Split::Test,
        frame: 100,
        dt: 0.4,
        frames: vec![80, 90, 100],
        transform: Frame2::new([10.0, 5.0], FRAC_PI_2),
        agents: vec![
            agent(
                "t",
                &[Some([-0.8, 0.0]), Some([-0.4, 0.0]), Some([0.0, 0.0])],
            ),
            agent("a", &[None, Some([1.0, 0.5]), Some([1.0, 1.0])]),
            agent(
                "b",
                &[Some([2.0, -2.0]), Some([2.0, -1.5]), Some([2.0, -1.0])],
            ),
            // Last step masked: its current position is the one before.
            agent("c", &[Some([5.0, 5.0]), Some([5.4, 5.0]), None]),
        ],
        future: vec![[0.4, 0.0], [0.8, 0.0], [1.2, 0.0]],
        future_mask: vec![true, true, true],
        lanes: vec![LaneSample {
            id: "l0".into(),
            points: vec![[0.0, 2.0], [4.0, 2.0]],
        }],
        dropped_agents: 0,
        dropped_lanes: 0,
    }
}

/// World-frame ground truth of [`sample`]: (10, 5.4), (10, 5.8), (10, 6.2).
const GT: [[f64; 2]; 3] = [[10.0, 5.4], [10.0, 5.8], [10.0, 6.2]];

fn mode(prob: f64, generator: usize, xy: Vec<[f64; 2]>) -> Mode {
    Mode {
        generator: Some(generator),
        ..Mode::new(prob, xy)
    }
}

fn shifted(dx: f64) -> Vec<[f64; 2]> {
    GT.iter().map(|p| [p[0] + dx, p[1]]).collect()
}

/// Edges 0 and 2: {t, a*}; 1: {a, b} (no target); 3: {t, a, b*}; 4: {t, a} without shortcut.
fn hypergraph() -> SampleHypergraph {
    let edge = |members: &[usize], shortcut: &[bool], c0: f32| Hyperedge {
        members: members.to_vec(),
        shortcut: shortcut.to_vec(),
        clustering: vec![c0, 0.5, 0.5, 0.1],
    };
    SampleHypergraph {
        agents: vec!["t".into(), "a".into(), "b".into(), "c".into()],
        hyperedges: vec![
            edge(&[0, 1], &[false, true], 0.9),
            edge(&[1, 2], &[false, false], 0.2),
            edge(&[0, 1], &[false, true], 0.7),
            edge(&[0, 1, 2], &[false, false, true], 0.6),
            edge(&[0, 1], &[false, false], 0.8),
        ],
        alpha: vec![0.5; 4],
        beta: vec![0.1; 4],
    }
}

/// Modes in generator order: 0 on the ground truth, 1 and 3 beside it, 2 jumping 10 m per
/// 0.4 s step (25 m/s, far above a pedestrian's 5 m/s).
fn prediction(s: &Sample) -> PredictionRecord {
    let mut r = record(
        s,
        vec![
            mode(0.5, 0, GT.to_vec()),
            mode(0.3, 1, shifted(0.5)),
            mode(0.15, 2, vec![[10.0, 15.0], [10.0, 25.0], [10.0, 35.0]]),
            mode(0.05, 3, shifted(-0.3)),
        ],
    );
    r.set_hypergraph(&hypergraph());
    r
}

fn options(frame: SceneFrame) -> SceneOptions {
    SceneOptions {
        frame,
        label: "hand test".into(),
        dead_generators: vec![3],
    }
}

fn assert_point(p: Option<[f64; 2]>, want: [f64; 2]) {
    let p = p.unwrap_or([f64::NAN; 2]);
    assert_abs_diff_eq!(p[0], want[0], epsilon = 1e-6);
    assert_abs_diff_eq!(p[1], want[1], epsilon = 1e-6);
}

#[test]
fn groups_are_the_targets_hyperedges_merged_with_their_shortcuts() {
    let s = sample();
    let fig = SceneFigure::new(&s, &prediction(&s), &options(SceneFrame::World)).unwrap();
    assert!(fig.has_hypergraph);
    let got: Vec<(Vec<usize>, Vec<usize>, Vec<bool>)> = fig
        .groups
        .iter()
        .map(|g| (g.edges.clone(), g.members.clone(), g.shortcut.clone()))
        .collect();
    assert_eq!(
        got,
        vec![
            (vec![0, 2], vec![0, 1], vec![false, true]),
            (vec![3], vec![0, 1, 2], vec![false, false, true]),
            (vec![4], vec![0, 1], vec![false, false]),
        ]
    );
    assert_eq!(fig.groups[0].name(), "hyperedges 0, 2");
    assert_eq!(fig.groups[0].c_range(), "C = 0.70..0.90");
    assert_eq!(fig.groups[1].name(), "hyperedge 3");
    assert_eq!(fig.groups[1].c_range(), "C = 0.60");
    assert_eq!(fig.member_ids(&fig.groups[0]), "t a*");
    assert_eq!(fig.member_ids(&fig.groups[1]), "t a b*");
    assert_eq!(fig.agent_ids, ["t", "a", "b", "c"]);
}

#[test]
fn dead_and_implausible_modes_are_flagged_as_given() {
    let s = sample();
    let fig = SceneFigure::new(&s, &prediction(&s), &options(SceneFrame::World)).unwrap();
    let flags: Vec<(usize, bool, bool)> = fig
        .modes
        .iter()
        .map(|m| (m.generator, m.dead, m.implausible))
        .collect();
    assert_eq!(
        flags,
        [
            (0, false, false),
            (1, false, false),
            (2, false, true),
            (3, true, false)
        ]
    );
    assert_eq!(fig.dead_modes(), [3]);
    assert_eq!(fig.implausible_modes(), [2]);
    assert_eq!(fig.best_mode, Some(0));
    assert!(
        fig.title
            .starts_with("hand test · scene/100/t · minADE_4 0.00 m, minFDE_4 0.00 m"),
        "{}",
        fig.title
    );

    // No dead generators given: none dead; a generator index, not the position, decides.
    let mut r = prediction(&s);
    r.modes.swap(0, 3);
    let fig = SceneFigure::new(&s, &r, &options(SceneFrame::World)).unwrap();
    assert_eq!(fig.dead_modes(), [0]);
    assert_eq!(fig.best_mode, Some(3));
    let fig = SceneFigure::new(&s, &r, &SceneOptions::default()).unwrap();
    assert!(fig.dead_modes().is_empty());
}

#[test]
fn world_and_target_frames_place_every_point() {
    let s = sample();
    let r = prediction(&s);
    let world = SceneFigure::new(&s, &r, &options(SceneFrame::World)).unwrap();
    // Local (x, y) -> world (10 - y, 5 + x).
    assert_point(world.current[0], [10.0, 5.0]);
    assert_point(world.current[1], [9.0, 6.0]);
    assert_point(world.current[2], [11.0, 7.0]);
    assert_point(world.current[3], [5.0, 10.4]);
    assert!(world.histories[1][0].is_none() && world.histories[3][2].is_none());
    assert_point(world.histories[0][0], [10.0, 4.2]);
    assert_point(world.gt[2], [10.0, 6.2]);
    assert_point(world.modes[1].points.first().copied(), [10.5, 5.4]);
    assert_point(world.lanes[0].get(1).copied(), [8.0, 9.0]);
    assert_eq!(world.axes.0, "x (m, world)");

    let local = SceneFigure::new(&s, &r, &options(SceneFrame::Target)).unwrap();
    assert_point(local.current[3], [5.4, 5.0]);
    assert_point(local.gt[2], [1.2, 0.0]);
    // World (10.5, 5.4) is local (0.4, -0.5).
    assert_point(local.modes[1].points.first().copied(), [0.4, -0.5]);
    assert_point(local.lanes[0].get(1).copied(), [4.0, 2.0]);
    assert_eq!(local.axes.0, "x along the target's heading (m)");
}

#[test]
fn a_record_of_another_sample_or_other_agents_is_refused() {
    let s = sample();
    let mut r = prediction(&s);
    r.sample_id = "scene/101/t".into();
    let e = SceneFigure::new(&s, &r, &SceneOptions::default()).unwrap_err();
    assert!(matches!(e, EvalError::Invalid(_)), "{e}");
    assert!(e.to_string().contains("scene/101/t"), "{e}");

    let mut r = prediction(&s);
    let mut h = hypergraph();
    h.agents[2] = "x".into();
    r.set_hypergraph(&h);
    let e = SceneFigure::new(&s, &r, &SceneOptions::default()).unwrap_err();
    assert!(e.to_string().contains("not the sample's"), "{e}");

    // Without a hypergraph (ablation C): no groups.
    let r = record(&s, prediction(&s).modes);
    let fig = SceneFigure::new(&s, &r, &SceneOptions::default()).unwrap();
    assert!(!fig.has_hypergraph && fig.groups.is_empty());
}

#[test]
fn convex_hull_of_hand_computed_points() {
    // A pentagon with two inner points and one on an edge.
    let pts = [
        [1.0, 3.0],
        [2.0, 1.0], // inside
        [0.0, 0.0],
        [4.0, 0.0],
        [3.0, 3.0],
        [2.0, 3.0], // on the edge (1, 3)-(3, 3)
        [2.0, -1.0],
        [1.0, 1.0], // inside
        [4.0, 0.0], // duplicate
    ];
    assert_eq!(
        convex_hull(&pts),
        vec![[0.0, 0.0], [2.0, -1.0], [4.0, 0.0], [3.0, 3.0], [1.0, 3.0]]
    );
    assert_eq!(
        convex_hull(&[[1.0, 1.0], [0.0, 2.0], [1.0, 1.0]]),
        vec![[0.0, 2.0], [1.0, 1.0]]
    );
    // Collinear points only: the two ends.
    assert_eq!(
        convex_hull(&[[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]),
        vec![[0.0, 0.0], [2.0, 2.0]]
    );
}

#[test]
fn png_and_svg_are_written_with_the_marked_legend() {
    let dir = std::env::temp_dir().join(format!("nest-eval-scene-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let s = sample();
    let fig = SceneFigure::new(&s, &prediction(&s), &options(SceneFrame::World)).unwrap();

    let png = dir.join("scene.png");
    write_figure(&fig, &png).unwrap();
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    assert!(bytes.len() > 10_000, "PNG of {} bytes", bytes.len());

    let svg = dir.join("scene.SVG");
    write_figure(&fig, &svg).unwrap();
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg"), "{}", &text[..40.min(text.len())]);
    for want in [
        "scene/100/t",
        "minADE_4 0.00 m",
        // Legend lines wrap after a comma beyond 46 characters.
        "\nhyperedges 0, 2: 2 agents (1 by shortcut),\n",
        "\nC = 0.70..0.90\n",
        "\nhyperedge 3: 3 agents (1 by shortcut),\n",
        "\nC = 0.60\n",
        "\nhyperedge 4: 2 agents, C = 0.80\n",
        "1 mode never selected (dead generators)",
        "1 implausible mode (speed/accel limits)",
        "mode 0: p = 0.500  (lowest ADE)",
        "mode 1: p = 0.300",
        "other agents&apos; histories (3)",
        "lanes (1)",
    ] {
        assert!(text.contains(want), "the SVG lacks {want:?}");
    }
    // The marked modes are not listed as regular ones.
    assert!(!text.contains("mode 2: p ="));
    assert!(!text.contains("mode 3: p ="));

    let e = write_figure(&fig, &dir.join("scene.pdf")).unwrap_err();
    assert!(matches!(e, EvalError::Config(_)), "{e}");
    assert!(e.to_string().contains(".png or .svg"), "{e}");
    assert_eq!(
        FigureFormat::of(std::path::Path::new("a/b.Png")).unwrap(),
        FigureFormat::Png
    );
    std::fs::remove_dir_all(&dir).ok();
}
