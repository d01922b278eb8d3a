//! The CommonRoad adapter on scenarios in the genuine 2020a XML layout: the fixtures of
//! `tests/fixtures/commonroad/` (written by `scripts/commonroad_fixtures.py`, whose docstring
//! lists the hand-designed values checked here), every error path with its file, line and
//! column, the registry's `all` selection, and the nine bundled NGSIM US-101 scenarios.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use approx::assert_abs_diff_eq;
use nest_data::commonroad::{
    CommonRoad, CommonRoadOptions, agent_class, parse_scenario, read_scenario, scenario_files,
};
use nest_data::dataset::build_all;
use nest_data::registry::Source;
use nest_data::{AgentClass, DataError, Dataset, SampleSpec, Selection, Split};
use sha2::Digest;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/commonroad")
}

fn us101() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data/commonroad/us101")
}

fn highway_text() -> String {
    std::fs::read_to_string(fixtures().join("highway.xml")).unwrap()
}

#[test]
fn the_fixture_parses_to_the_hand_computed_tracks_and_lanes() {
    let sc = read_scenario(&fixtures().join("highway.xml"), Split::Test).unwrap();
    assert_eq!(sc.time_step_size, 0.1);
    let meta = &sc.scene.meta;
    assert_eq!(meta.dataset, "commonroad");
    assert_eq!(meta.scene_id, "commonroad/ZAM_Fixture-1_1_T-1");
    assert_eq!(meta.frame_rate, 10.0);
    assert_eq!(meta.split, Split::Test);
    assert_eq!(sc.static_obstacles, 1);
    assert_eq!(
        sc.obstacle_types
            .iter()
            .map(|(k, n)| (k.as_str(), *n))
            .collect::<Vec<_>>(),
        vec![("car", 1), ("pedestrian", 1), ("truck", 1)]
    );
    let t = &sc.scene.tracks;
    assert_eq!(
        t.iter().map(|t| t.id.as_str()).collect::<Vec<_>>(),
        ["1", "2", "3"]
    );
    // Car 1: x = 10 + 2 t, y = 1.75, 20 m/s along +x, acceleration 0, 4.5 x 1.8 m.
    let car = &t[0];
    assert_eq!(car.class, AgentClass::Vehicle);
    assert_eq!(car.frames, (0..40).collect::<Vec<i64>>());
    assert_eq!((car.x[0], car.x[5], car.x[39]), (10.0, 20.0, 88.0));
    assert!(car.y.iter().all(|&y| y == 1.75));
    assert_eq!(car.vx.as_ref().unwrap()[7], 20.0);
    assert_eq!(car.vy.as_ref().unwrap()[7], 0.0);
    assert_eq!(car.heading.as_ref().unwrap()[0], 0.0);
    assert_eq!(car.ax.as_ref().unwrap(), &vec![0.0; 40]);
    assert_eq!((car.length, car.width), (Some(4.5), Some(1.8)));
    // Truck 2: no acceleration element, so no accelerations; x = 1.5 t.
    let truck = &t[1];
    assert_eq!(truck.class, AgentClass::Vehicle);
    assert_eq!((truck.x[3], truck.y[3]), (4.5, -1.75));
    assert_eq!(truck.vx.as_ref().unwrap()[0], 15.0);
    assert!(truck.ax.is_none() && truck.ay.is_none());
    assert_eq!((truck.length, truck.width), (Some(12.0), Some(2.5)));
    // Pedestrian 3: steps 10..14, a circle (no size), 1 m/s at 1.5708 rad: (cos, sin) of it.
    let ped = &t[2];
    assert_eq!(ped.class, AgentClass::Pedestrian);
    assert_eq!(ped.frames, vec![10, 11, 12, 13, 14]);
    assert_eq!((ped.x[4], ped.y[4]), (50.0, 5.4));
    assert_abs_diff_eq!(ped.vx.as_ref().unwrap()[0], -3.67e-6, epsilon = 1e-8);
    assert_abs_diff_eq!(ped.vy.as_ref().unwrap()[0], 1.0, epsilon = 1e-10);
    assert_eq!((ped.length, ped.width), (None, None));
    // Lanelets: centrelines are the bounds' pairwise midpoints.
    let lanes = &sc.scene.lanes;
    assert_eq!(lanes.len(), 2);
    assert_eq!(lanes[0].id, "100");
    assert_eq!(
        lanes[0].centreline,
        vec![[0.0, 1.75], [50.0, 1.75], [100.0, 1.75]]
    );
    assert_eq!(lanes[0].left.as_ref().unwrap()[1], [50.0, 3.5]);
    assert_eq!(lanes[0].right.as_ref().unwrap()[2], [100.0, 0.0]);
    assert_eq!(lanes[0].successors, vec!["101".to_string()]);
    assert_eq!(lanes[0].flags, vec!["highway".to_string()]);
    assert_eq!(lanes[1].centreline[1], [50.0, -1.75]);
    assert!(lanes[1].flags.is_empty() && lanes[1].successors.is_empty());
}

#[test]
fn obstacle_types_map_to_agent_classes() {
    for (name, class) in [
        ("car", AgentClass::Vehicle),
        ("truck", AgentClass::Vehicle),
        ("bus", AgentClass::Vehicle),
        ("motorcycle", AgentClass::Vehicle),
        ("bicycle", AgentClass::Cyclist),
        ("pedestrian", AgentClass::Pedestrian),
        ("unknown", AgentClass::Other),
    ] {
        assert_eq!(agent_class(name), Some(class), "{name}");
    }
    assert_eq!(agent_class("Car"), None);
    assert_eq!(agent_class("spaceship"), None);
}

#[test]
fn windows_resample_10_hz_steps_to_the_5_hz_spec() {
    let spec = SampleSpec::ngsim();
    let data = CommonRoad::load(&fixtures(), &spec, &CommonRoadOptions::default()).unwrap();
    let s = data.stats();
    assert_eq!((s.files, s.agents, s.lanes), (2, 4, 2));
    // Current steps c with c - 30 .. c every 2 steps annotated and c + 2 annotated:
    // cars 1 and 2 (steps 0..39): c = 30, 32, 34, 36; car 7 (0..35): c = 30, 32; the
    // pedestrian (5 steps) has none.
    assert_eq!(
        (s.samples, s.obstacles_too_short, s.static_obstacles),
        (10, 1, 1)
    );
    assert_eq!(data.len(), 10);
    let samples = build_all(&data).unwrap();
    let first = &samples[0];
    assert_eq!((first.target().id.as_str(), first.frame), ("1", 30));
    assert_eq!(first.dt, 0.2);
    let hist = first.history_world();
    assert_eq!(hist.len(), 16);
    // Steps 0, 2, ..., 30 of x = 10 + 2 t.
    assert_abs_diff_eq!(hist[0].unwrap()[0], 10.0, epsilon = 1e-9);
    assert_abs_diff_eq!(hist[15].unwrap()[0], 70.0, epsilon = 1e-9);
    assert_abs_diff_eq!(hist[15].unwrap()[1], 1.75, epsilon = 1e-9);
    let fut = first.future_world();
    assert_eq!(fut.len(), 25);
    // Steps 32, 34, 36, 38 exist, the rest of the 5 s is past the track's end.
    assert_eq!(fut.iter().filter(|p| p.is_some()).count(), 4);
    assert_abs_diff_eq!(fut[0].unwrap()[0], 74.0, epsilon = 1e-9);
    assert_abs_diff_eq!(fut[3].unwrap()[0], 86.0, epsilon = 1e-9);
    assert!(fut[4].is_none());
    // The truck in the other lane is a neighbour; the lanes are in the sample.
    assert!(first.agents.iter().any(|a| a.id == "2"));
    assert!(!first.lanes.is_empty());
    // Stride 2 spec steps: c = 30, 34 for cars 1 and 2, c = 30 for car 7.
    let strided = CommonRoad::load(&fixtures(), &spec, &CommonRoadOptions { stride: 2 }).unwrap();
    assert_eq!(strided.len(), 5);
    assert!(CommonRoad::load(&fixtures(), &spec, &CommonRoadOptions { stride: 0 }).is_err());
    // 10 Hz steps do not resample to 3 Hz.
    let mut three = spec.clone();
    three.rate_hz = 3.0;
    assert!(matches!(
        CommonRoad::load(&fixtures(), &three, &CommonRoadOptions::default()),
        Err(DataError::InvalidConfig {
            field: "rate_hz",
            ..
        })
    ));
    assert_eq!(scenario_files(&fixtures()).unwrap().len(), 2);
}

fn source(split: Selection) -> Source {
    Source {
        dataset: "commonroad".into(),
        path: Some(fixtures()),
        fold: None,
        split,
        highd: Default::default(),
        av2: Default::default(),
        nuscenes: Default::default(),
        ngsim: Default::default(),
        argoverse1: Default::default(),
        commonroad: Default::default(),
    }
}

#[test]
fn the_registry_reads_commonroad_as_a_test_set() {
    let all = source(Selection::All);
    let spec = all.default_spec().unwrap();
    assert_eq!(spec, SampleSpec::ngsim());
    let opened = all.open(&spec).unwrap();
    assert_eq!(opened.len(), 10);
    let inspection = opened.inspect("commonroad", Selection::All).unwrap();
    assert_eq!((inspection.files, inspection.agents), (2, 4));
    assert_eq!(inspection.split, "all");
    assert_eq!(inspection.lanes, Some(2));
    assert_eq!(inspection.skipped["obstacles_too_short"], 1);
    assert_eq!(inspection.skipped["static_obstacles"], 1);
    assert_eq!(inspection.counts["obstacles_car"], 2);
    assert_eq!(all.source_files().unwrap().len(), 2);
    // `test` is the same set; train and val do not exist.
    assert_eq!(source(Split::Test.into()).open(&spec).unwrap().len(), 10);
    for split in [Split::Train, Split::Val] {
        match source(split.into()).open(&spec) {
            Err(DataError::InvalidConfig { field, reason, .. }) => {
                assert_eq!(field, "split");
                assert!(reason.contains("test set"), "{reason}");
            }
            other => panic!(
                "{split}: expected an error, got {:?}",
                other.map(|o| o.len())
            ),
        }
    }
    let mut no_path = source(Selection::All);
    no_path.path = None;
    assert!(no_path.open(&spec).is_err());
}

#[test]
fn split_all_is_refused_where_the_protocol_fixes_the_split() {
    let mut eth = source(Selection::All);
    eth.dataset = "eth_ucy".into();
    eth.path = None;
    eth.fold = Some(nest_data::eth_ucy::Fold::Zara1);
    match eth.open(&SampleSpec::eth_ucy()) {
        Err(DataError::InvalidConfig { field, reason, .. }) => {
            assert_eq!(field, "split");
            assert!(reason.contains("not available for eth_ucy"), "{reason}");
        }
        other => panic!("expected an error, got {:?}", other.map(|o| o.len())),
    }
}

/// The 1-based line and column of the first occurrence of `needle` in `text`.
fn line_col(text: &str, needle: &str) -> (usize, usize) {
    let at = text
        .find(needle)
        .unwrap_or_else(|| panic!("{needle:?} not in the text"));
    let before = &text[..at];
    let line = before.matches('\n').count() + 1;
    let col = at - before.rfind('\n').map_or(0, |i| i + 1) + 1;
    (line, col)
}

/// The parse error of `text`: (line, column, message).
fn parse_error(text: &str) -> (usize, String, String) {
    match parse_scenario(Path::new("bad.xml"), text, Split::Test) {
        Err(DataError::Parse {
            path,
            row,
            column,
            message,
        }) => {
            assert_eq!(path, Path::new("bad.xml"));
            (row, column, message)
        }
        other => panic!("expected a parse error, got {:?}", other.map(|s| s.scene)),
    }
}

#[test]
fn every_error_names_file_line_and_column() {
    let good = highway_text();
    // (what, edited text, the text the error points at (its first occurrence in the edited
    // text), column path, message fragment)
    let replace = |from: &str, to: &str| good.replacen(from, to, 1);
    let cases: Vec<(&str, String, &str, &str, &str)> = vec![
        (
            "not XML",
            replace("</leftBound>", "</rightBound>"),
            "</rightBound>",
            "(xml)",
            "not XML",
        ),
        (
            "root",
            good.replace("<commonRoad ", "<scenario ")
                .replace("</commonRoad>", "</scenario>"),
            "<scenario ",
            "(scenario)",
            "not <commonRoad>",
        ),
        (
            "missing timeStepSize",
            replace(" timeStepSize=\"0.1\"", ""),
            "<commonRoad",
            "(commonRoad)",
            "missing attribute timeStepSize",
        ),
        (
            "non-numeric timeStepSize",
            replace("timeStepSize=\"0.1\"", "timeStepSize=\"0.1s\""),
            "0.1s",
            "(commonRoad > timeStepSize)",
            "\"0.1s\" is not a number",
        ),
        (
            "zero timeStepSize",
            replace("timeStepSize=\"0.1\"", "timeStepSize=\"0\""),
            "0\">",
            "(commonRoad > timeStepSize)",
            "not a positive finite",
        ),
        (
            "non-numeric velocity",
            replace("<exact>20</exact>", "<exact>fast</exact>"),
            "<exact>fast",
            "(dynamicObstacle 1 > initialState > velocity > exact)",
            "\"fast\" is not a number",
        ),
        (
            "non-finite position",
            replace("<x>10</x>", "<x>NaN</x>"),
            "<x>NaN",
            "(dynamicObstacle 1 > initialState > position > point > x)",
            "NaN is not finite",
        ),
        (
            "infinite length",
            replace("<length>4.5</length>", "<length>inf</length>"),
            "<length>inf",
            "(dynamicObstacle 1 > shape > rectangle > length)",
            "inf is not finite",
        ),
        (
            "missing velocity",
            replace(
                "      <velocity>\n        <exact>20</exact>\n      </velocity>\n",
                "",
            ),
            "<initialState>",
            "(dynamicObstacle 1 > initialState > velocity)",
            "missing <velocity>",
        ),
        (
            "missing y",
            replace("          <y>1.75</y>\n", ""),
            "<point>\n          <x>10",
            "(dynamicObstacle 1 > initialState > position > point > y)",
            "missing <y>",
        ),
        (
            "duplicate id",
            replace("<dynamicObstacle id=\"2\">", "<dynamicObstacle id=\"1\">"),
            "<dynamicObstacle id=\"1\">\n    <type>truck",
            "(dynamicObstacle 1)",
            "duplicate obstacle id 1 (first on line",
        ),
        (
            "time going back",
            replace("<exact>5</exact>", "<exact>4</exact>"),
            "<time>\n          <exact>4</exact>\n        </time>\n        <velocity>\n          <exact>20</exact>\n        </velocity>\n        <acceleration>\n          <exact>0</exact>\n        </acceleration>\n      </state>\n      <state>\n        <position>\n          <point>\n            <x>22",
            "(dynamicObstacle 1 > trajectory > state > time)",
            "obstacle 1: time step 4 after 4: time steps must increase",
        ),
        (
            "non-integer time",
            replace("<exact>5</exact>", "<exact>5.5</exact>"),
            "<exact>5.5",
            "(dynamicObstacle 1 > trajectory > state > time > exact)",
            "5.5 is not an integer time step",
        ),
        (
            "unknown type",
            replace("<type>truck</type>", "<type>spaceship</type>"),
            "<type>spaceship",
            "(dynamicObstacle 2 > type)",
            "unknown obstacle type \"spaceship\"",
        ),
        (
            "unequal bounds",
            replace(
                "      <point>\n        <x>100</x>\n        <y>0</y>\n      </point>\n    </rightBound>",
                "    </rightBound>",
            ),
            "<rightBound>",
            "(lanelet 100 > rightBound)",
            "2 points, the leftBound 3",
        ),
    ];
    for (what, text, at, column_path, fragment) in cases {
        let (line, col, message) = parse_error(&text);
        let (want_line, want_col) = line_col(&text, at);
        assert_eq!(line, want_line, "{what}: {message}");
        assert!(message.contains(fragment), "{what}: {message}");
        assert!(col.ends_with(column_path), "{what}: {col}");
        if what != "not XML" {
            // The XML error's column is where the parser stopped, inside the bad tag.
            assert_eq!(col, format!("{want_col} {column_path}"), "{what}");
        }
    }
}

#[test]
fn an_error_displays_file_line_and_column() {
    let text = highway_text().replacen("<type>truck</type>", "<type>tram</type>", 1);
    let err = parse_scenario(Path::new("s/bad.xml"), &text, Split::Test).unwrap_err();
    let (line, col) = line_col(&text, "<type>tram");
    assert_eq!(
        err.to_string(),
        format!(
            "s/bad.xml:{line}: column {col} (dynamicObstacle 2 > type): unknown obstacle type \
             \"tram\" (car, truck, bus, motorcycle, bicycle, pedestrian, priorityVehicle, \
             parkedVehicle, taxi, train, unknown, ...)"
        )
    );
}

#[test]
fn unreadable_and_non_utf8_files_are_errors() {
    let dir = std::env::temp_dir().join(format!("nest-commonroad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("latin1.xml");
    std::fs::write(
        &file,
        b"<?xml version=\"1.0\"?>\n<commonRoad timeStepSize=\"0.1\">\xe9",
    )
    .unwrap();
    match read_scenario(&file, Split::Test) {
        Err(DataError::Parse {
            row,
            column,
            message,
            ..
        }) => {
            assert_eq!((row, column.as_str()), (2, "32 (xml)"));
            assert_eq!(message, "not UTF-8 text");
        }
        other => panic!("expected a parse error, got {:?}", other.map(|s| s.scene)),
    }
    assert!(matches!(
        read_scenario(&dir.join("missing.xml"), Split::Test),
        Err(DataError::Io { .. })
    ));
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    assert!(matches!(
        CommonRoad::load(&empty, &SampleSpec::ngsim(), &CommonRoadOptions::default()),
        Err(DataError::InvalidConfig { field: "path", .. })
    ));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_bundled_us101_files_are_the_recorded_ones() {
    let sums = std::fs::read_to_string(us101().join("SHA256SUMS")).unwrap();
    let mut n = 0;
    for line in sums.lines() {
        let (hash, name) = line.split_once("  ").unwrap();
        let bytes = std::fs::read(us101().join(name)).unwrap();
        let digest = sha2::Sha256::digest(&bytes);
        let hex: String = digest.iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(hex, hash, "{name}");
        n += 1;
    }
    assert_eq!(n, 10); // nine scenarios and the licence
}

#[test]
fn the_us101_scenarios_have_the_counted_obstacles_samples_and_plausible_speeds() {
    let spec = SampleSpec::ngsim();
    let data = CommonRoad::load(&us101(), &spec, &CommonRoadOptions::default()).unwrap();
    let s = data.stats();
    // Counted independently (Python's xml.etree over the nine files): 245 car obstacles,
    // 74 lanelets, 4333 windows (3 s at 5 Hz and one future step), 53 obstacles too short.
    assert_eq!((s.files, s.agents, s.lanes), (9, 245, 74));
    assert_eq!(s.obstacle_types.get("car"), Some(&245));
    assert_eq!(s.obstacle_types.len(), 1);
    assert_eq!((s.samples, s.obstacles_too_short), (4333, 53));
    let mut per_file: Vec<(String, usize)> = data
        .scenes()
        .map(|sc| (sc.meta.scene_id.clone(), sc.tracks.len()))
        .collect();
    per_file.sort();
    assert_eq!(
        per_file[0],
        ("commonroad/USA_US101-11_4_T-1".to_string(), 32)
    );
    for scene in data.scenes() {
        assert_eq!(scene.meta.frame_rate, 10.0);
        for t in &scene.tracks {
            for k in 1..t.len() {
                let dt = (t.frames[k] - t.frames[k - 1]) as f64 * 0.1;
                let v = (t.x[k] - t.x[k - 1]).hypot(t.y[k] - t.y[k - 1]) / dt;
                assert!(
                    v < 60.0,
                    "{} obstacle {}: {v} m/s",
                    scene.meta.scene_id,
                    t.id
                );
            }
            let vx = t.vx.as_ref().unwrap();
            let vy = t.vy.as_ref().unwrap();
            assert!(vx.iter().zip(vy).all(|(a, b)| a.hypot(*b) < 60.0));
        }
    }
    // The registry's `all` is the same set, and every sample builds.
    let mut src = source(Selection::All);
    src.path = Some(us101());
    let samples = build_all(&src.open(&spec).unwrap()).unwrap();
    assert_eq!(samples.len(), 4333);
    assert!(samples.iter().all(|s| s.split == Split::Test));
}

/// Prefixes and single-byte corruptions of a fixture parse to a scenario or an error, never a
/// panic, and a scenario that parses builds its samples (the fuzz target's property, on a
/// deterministic sweep).
#[test]
fn no_prefix_or_corruption_of_a_fixture_panics() {
    let text = std::fs::read_to_string(fixtures().join("second.xml")).unwrap();
    let spec = SampleSpec {
        history: 3,
        future: 2,
        ..SampleSpec::ngsim()
    };
    let check = |t: &str| {
        if let Ok(sc) = parse_scenario(Path::new("x.xml"), t, Split::Test) {
            if let Ok(ds) = CommonRoad::from_scenarios(vec![sc], &spec, &Default::default()) {
                for i in 0..ds.len().min(4) {
                    ds.get(i).unwrap();
                }
            }
        }
    };
    let bytes = text.as_bytes();
    for end in (0..bytes.len()).step_by(13) {
        check(std::str::from_utf8(&bytes[..end]).unwrap());
    }
    for at in (0..bytes.len()).step_by(29) {
        for b in [b'<', b'>', b'"', b'-', b'9', b' '] {
            let mut c = bytes.to_vec();
            c[at] = b;
            check(std::str::from_utf8(&c).unwrap());
        }
    }
}
