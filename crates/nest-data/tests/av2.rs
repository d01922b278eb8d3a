//! Argoverse 2: the four bundled real scenarios (both Parquet writer variants: pyarrow 7 for
//! train / val / test, fastparquet for the av2-api fixture) load with their lanes, and agree
//! with an independent reference read with pyarrow and json, whose centrelines come from the
//! devkit (`scripts/av2_reference.py` → `tests/golden/av2_reference.json`); the focal (and on
//! request the scored) tracks are the targets; the test scenario's targets have no future; a
//! missing map is reported; bad tables and maps are errors naming file, row and column
//! (`scripts/av2_fixtures.py` → `tests/fixtures/av2/`).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nest_data::av2::{
    Av2, Av2Options, ScenarioPaths, bundled_root, every_scenario_dirs, parse_map, parse_scenario,
    read_scenario, scenario_dirs,
};
use nest_data::registry::Source;
use nest_data::sample::{FEAT_COS, FEAT_SIN, FEAT_VX, FEAT_VY, FEAT_X, FEAT_Y};
use nest_data::{AgentClass, DataError, Dataset, SampleSpec, Split};

fn golden() -> BTreeMap<String, serde_json::Value> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/golden/av2_reference.json"
    );
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/av2")).join(name)
}

fn load(dir: &Path, scored: bool) -> Av2 {
    Av2::load(
        dir,
        Split::Test,
        &SampleSpec::av2(),
        &Av2Options {
            scored_targets: scored,
            ..Av2Options::default()
        },
    )
    .unwrap()
}

fn f64s(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn bundled_scenarios_agree_with_the_pyarrow_and_devkit_reference() {
    let golden = golden();
    assert_eq!(golden.len(), 4);
    for (key, g) in &golden {
        let ds = load(&bundled_root().join(key), true);
        let [summary] = ds.scenarios() else {
            panic!("{key}: one scenario")
        };
        let scene = ds.scenes().next().unwrap();
        assert_eq!(summary.id, g["scenario_id"].as_str().unwrap(), "{key}");
        assert_eq!(summary.city.as_deref(), g["city"].as_str(), "{key}");
        assert_eq!(
            summary.tracks as u64,
            g["tracks"].as_u64().unwrap(),
            "{key}"
        );
        assert_eq!(summary.rows as u64, g["rows"].as_u64().unwrap(), "{key}");
        let focal_id = g["focal_track_id"].as_str().unwrap();
        assert_eq!(summary.focal_track_id.as_deref(), Some(focal_id), "{key}");
        let scored: Vec<&str> = g["scored_track_ids"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap())
            .collect();
        assert_eq!(summary.scored_track_ids, scored, "{key}");
        assert_eq!(
            summary.current_step,
            g["last_observed_step"].as_i64(),
            "{key}"
        );
        assert_eq!(summary.last_step, g["last_step"].as_i64(), "{key}");
        assert!(summary.has_map);
        assert_eq!(
            summary.lanes as u64,
            g["lane_segments"].as_u64().unwrap(),
            "{key}"
        );

        // Classes: the devkit's object types folded into AgentClass.
        let mut by_class: BTreeMap<AgentClass, u64> = BTreeMap::new();
        for (t, n) in g["tracks_by_object_type"].as_object().unwrap() {
            let class = match t.as_str() {
                "vehicle" | "bus" | "motorcyclist" => AgentClass::Vehicle,
                "pedestrian" => AgentClass::Pedestrian,
                "cyclist" => AgentClass::Cyclist,
                _ => AgentClass::Other,
            };
            *by_class.entry(class).or_default() += n.as_u64().unwrap();
        }
        let mut ours: BTreeMap<AgentClass, u64> = BTreeMap::new();
        for t in &scene.tracks {
            *ours.entry(t.class).or_default() += 1;
        }
        assert_eq!(ours, by_class, "{key}: classes");

        // The focal track at the last observed step, exactly as stored.
        let focal = scene.tracks.iter().find(|t| t.id == focal_id).unwrap();
        assert_eq!(focal.len() as u64, g["focal_rows"].as_u64().unwrap());
        let r = focal.index_of(49).unwrap();
        let at = &g["focal_at_last_observed"];
        assert_eq!(
            [focal.x[r], focal.y[r]].to_vec(),
            f64s(&at["position"]),
            "{key}"
        );
        let (vx, vy) = (focal.vx.as_ref().unwrap(), focal.vy.as_ref().unwrap());
        assert_eq!([vx[r], vy[r]].to_vec(), f64s(&at["velocity"]), "{key}");
        assert_eq!(
            focal.heading.as_ref().unwrap()[r],
            at["heading"].as_f64().unwrap()
        );

        // Every lane segment: the devkit's centreline (golden rounded to 1e-6 m), successors,
        // flags.
        let lanes = g["lanes"].as_object().unwrap();
        assert_eq!(scene.lanes.len(), lanes.len());
        for lane in &scene.lanes {
            let expected = &lanes[&lane.id];
            let centre = expected["centreline"].as_array().unwrap();
            assert_eq!(
                lane.centreline.len(),
                centre.len(),
                "{key} lane {}",
                lane.id
            );
            for (p, q) in lane.centreline.iter().zip(centre) {
                let q = f64s(q);
                assert!(
                    (p[0] - q[0]).abs() <= 1e-6 && (p[1] - q[1]).abs() <= 1e-6,
                    "{key} lane {}: {p:?} vs {q:?}",
                    lane.id
                );
            }
            let successors: Vec<&str> = expected["successors"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_str().unwrap())
                .collect();
            assert_eq!(lane.successors, successors, "{key} lane {}", lane.id);
            assert_eq!(
                lane.flags[0],
                expected["lane_type"].as_str().unwrap().to_lowercase()
            );
            assert_eq!(
                lane.flags.iter().any(|f| f == "intersection"),
                expected["is_intersection"].as_bool().unwrap()
            );
        }
    }
}

#[test]
fn the_focal_track_is_the_target_in_its_own_frame() {
    let g = &golden()["train/0a0a2bb7-c4f4-44cd-958a-9ee15cb34aca"];
    let ds = load(&bundled_root().join("train"), false);
    assert_eq!(ds.len(), 1);
    let s = ds.get(0).unwrap();
    assert_eq!(s.target().id, "89320");
    assert_eq!(s.frame, 49);
    assert_eq!(s.frames, (0..110).collect::<Vec<i64>>());
    assert_eq!(s.id, "0a0a2bb7-c4f4-44cd-958a-9ee15cb34aca/49/89320");
    let at = &g["focal_at_last_observed"];
    // Origin at the focal position at step 49, x along its recorded heading.
    assert_eq!(s.transform.origin.to_vec(), f64s(&at["position"]));
    assert_eq!(s.transform.heading, at["heading"].as_f64().unwrap());
    let t = s.target();
    assert_eq!(t.features.len(), 50);
    assert!(t.mask.iter().all(|&m| m));
    let cur = t.features[49];
    assert_eq!((cur[FEAT_X], cur[FEAT_Y]), (0.0, 0.0));
    assert!((cur[FEAT_SIN]).abs() < 1e-6 && (cur[FEAT_COS] - 1.0).abs() < 1e-6);
    // The recorded velocity, rotated into the frame: its length is the recorded speed.
    let v = f64s(&at["velocity"]);
    let speed = v[0].hypot(v[1]);
    let local = f64::from(cur[FEAT_VX]).hypot(f64::from(cur[FEAT_VY]));
    assert!((speed - local).abs() < 1e-5, "{speed} vs {local}");
    // 60 future steps, all annotated (the focal track has all 110 steps).
    assert_eq!(s.future.len(), 60);
    assert!(s.future_mask.iter().all(|&m| m));
    let hist = s.history_world();
    let p = hist[49].unwrap();
    let q = f64s(&at["position"]);
    assert!((p[0] - q[0]).abs() < 1e-3 && (p[1] - q[1]).abs() < 1e-3);
    // Lanes nearby, resampled to the spec's points; neighbours nearest first.
    assert!(!s.lanes.is_empty() && s.lanes.len() <= 128);
    assert!(s.lanes.iter().all(|l| l.points.len() == 20));
    assert!(s.agents.len() > 1 && s.agents.len() <= 64);
}

#[test]
fn scored_tracks_are_extra_targets_when_asked() {
    let dir = bundled_root().join("train");
    assert_eq!(load(&dir, false).len(), 1);
    let ds = load(&dir, true);
    let ids: Vec<String> = (0..ds.len())
        .map(|i| ds.get(i).unwrap().target().id.clone())
        .collect();
    assert_eq!(ids, ["89320", "89205", "89247"]);
    assert!((0..ds.len()).all(|i| ds.get(i).unwrap().frame == 49));
}

#[test]
fn the_test_split_scenario_loads_with_targets_that_have_no_future() {
    let ds = load(&bundled_root().join("test"), true);
    assert_eq!(ds.len(), 1);
    assert_eq!(ds.stats().samples_without_future, 1);
    let s = ds.get(0).unwrap();
    assert_eq!(s.target().id, "9024");
    assert_eq!(s.frame, 49);
    assert!(s.target().mask.iter().all(|&m| m));
    assert_eq!(s.future_mask.len(), 60);
    assert!(s.future_mask.iter().all(|&m| !m));
    assert!(s.future_world().iter().all(Option::is_none));
    assert!(!s.lanes.is_empty());
}

#[test]
fn a_folder_of_scenarios_and_the_inspect_summary() {
    // A folder of scenario folders: here the parent of the bundled fixture.
    let found = scenario_dirs(&bundled_root().join("av2-api_fixture")).unwrap();
    assert_eq!(found.len(), 1);
    assert!(found[0].map.is_some());
    // One scenario folder directly.
    let one = scenario_dirs(found[0].parquet.parent().unwrap()).unwrap();
    assert_eq!(one, found);
    assert!(matches!(
        scenario_dirs(&bundled_root()),
        Err(DataError::InvalidConfig { field: "path", .. })
    ));

    let golden = golden();
    for split in ["train", "val", "test"] {
        let g = golden.iter().find(|(k, _)| k.starts_with(split)).unwrap().1;
        let source = Source {
            dataset: "av2".into(),
            path: Some(bundled_root().join(split)),
            fold: None,
            split: split.parse::<Split>().unwrap().into(),
            highd: Default::default(),
            av2: Av2Options::default(),
            nuscenes: Default::default(),
            ngsim: Default::default(),
            argoverse1: Default::default(),
            commonroad: Default::default(),
        };
        let spec = source.default_spec().unwrap();
        let report = source
            .open(&spec)
            .unwrap()
            .inspect("av2", source.split)
            .unwrap();
        assert_eq!(report.files, 2, "{split}");
        assert_eq!(
            report.agents as u64,
            g["tracks"].as_u64().unwrap(),
            "{split}"
        );
        assert_eq!(
            report.lanes,
            Some(g["lane_segments"].as_u64().unwrap() as usize)
        );
        assert_eq!(report.samples, 1);
        assert_eq!(
            report.samples_without_future,
            Some(usize::from(split == "test"))
        );
        assert_eq!(report.skipped["scenarios_without_map"], 0);
        let json = serde_json::to_value(&report).unwrap();
        assert!(json["lanes"].is_u64() && json["agents"].is_u64());
        assert_eq!(source.source_files().unwrap().len(), 2);
        // The dataset root with train/ val/ test/: each split reads its own folder only,
        // so a training run given the root never validates on its training scenarios.
        let root = Source {
            path: Some(bundled_root()),
            ..source.clone()
        };
        assert_eq!(
            root.source_files().unwrap(),
            source.source_files().unwrap(),
            "{split}"
        );
        assert!(
            root.source_files()
                .unwrap()
                .iter()
                .all(|f| f.starts_with(bundled_root().join(split))),
            "{split}"
        );
    }
}

#[test]
fn a_missing_map_is_reported_not_fatal() {
    let dir = std::env::temp_dir().join(format!("nest-av2-nomap-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let src = scenario_dirs(&bundled_root().join("val"))
        .unwrap()
        .remove(0);
    let dst = dir.join(src.parquet.file_name().unwrap());
    std::fs::copy(&src.parquet, &dst).unwrap();
    let ds = load(&dir, false);
    assert_eq!(ds.stats().scenarios_without_map, 1);
    assert_eq!(ds.stats().lanes, 0);
    assert_eq!(ds.len(), 1);
    assert!(ds.get(0).unwrap().lanes.is_empty());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_other_table_variant_loads() {
    // Integer track ids, int32 steps, float32 positions, category names in `track_category`,
    // rows out of time order.
    let s = read_scenario(&fixture("variant_int_ids.parquet")).unwrap();
    assert_eq!(s.id, "fixture");
    assert_eq!(s.focal_track_id.as_deref(), Some("1"));
    assert_eq!(s.tracks.len(), 2);
    assert_eq!(s.last_observed, Some(1));
    let t = &s.tracks[0];
    assert_eq!((t.id.as_str(), t.class), ("1", AgentClass::Vehicle));
    assert_eq!(t.frames, [0, 1, 2]);
    assert_eq!(t.x, [100.0, 101.0, 102.0]);
    assert_eq!(s.tracks[1].class, AgentClass::Pedestrian);
    let paths = ScenarioPaths {
        id: "fixture".into(),
        parquet: fixture("variant_int_ids.parquet"),
        map: None,
    };
    let spec = SampleSpec {
        history: 2,
        future: 1,
        ..SampleSpec::av2()
    };
    let ds = Av2::from_scenarios(&[paths], Split::Test, &spec, &Av2Options::default()).unwrap();
    let sample = ds.get(0).unwrap();
    assert_eq!(sample.frame, 1);
    // The focal vehicle drives along +x at 1 m per step: the future point is 1 m ahead.
    assert!((sample.future[0][0] - 1.0).abs() < 1e-5 && sample.future[0][1].abs() < 1e-5);
    assert_eq!(sample.agents[1].id, "2");
}

fn parse_err(result: nest_data::Result<impl std::fmt::Debug>) -> (PathBuf, usize, String, String) {
    match result {
        Err(DataError::Parse {
            path,
            row,
            column,
            message,
        }) => (path, row, column, message),
        other => panic!("expected a parse error, got {other:?}"),
    }
}

#[test]
fn bad_tables_are_errors_naming_file_row_and_column() {
    for (name, row, column, needle) in [
        ("missing_heading.parquet", 0, "heading", "missing column"),
        ("null_position.parquet", 3, "position_x", "null"),
        (
            "duplicate_step.parquet",
            3,
            "timestep",
            "second row at time step 1",
        ),
        ("unknown_type.parquet", 4, "object_type", "spaceship"),
        ("negative_step.parquet", 2, "timestep", "-1"),
        ("focal_mismatch.parquet", 1, "focal_track_id", "category 3"),
    ] {
        let (path, r, c, message) = parse_err(read_scenario(&fixture(name)));
        assert!(path.ends_with(name), "{name}: {path:?}");
        assert_eq!((r, c.as_str()), (row, column), "{name}: {message}");
        assert!(message.contains(needle), "{name}: {message}");
    }
    let (_, row, column, _) = parse_err(parse_scenario(Path::new("x.parquet"), b"PAR1".to_vec()));
    assert_eq!((row, column.as_str()), (0, "(file)"));
}

#[test]
fn damaged_real_tables_are_errors_or_scenarios_never_panics() {
    let path = scenario_dirs(&bundled_root().join("test")).unwrap()[0]
        .parquet
        .clone();
    let bytes = std::fs::read(&path).unwrap();
    // Truncations: the footer is gone, so every one is an error.
    for cut in [
        0,
        1,
        4,
        100,
        bytes.len() / 2,
        bytes.len() - 9,
        bytes.len() - 1,
    ] {
        assert!(
            parse_scenario(&path, bytes[..cut].to_vec()).is_err(),
            "cut {cut}"
        );
    }
    // Flipped bytes spread over the file: any outcome but a panic.
    let mut state = 0x2545_f491_4f6c_dd1d_u64;
    for _ in 0..200 {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        let mut damaged = bytes.clone();
        let at = (state % bytes.len() as u64) as usize;
        damaged[at] ^= (state >> 56) as u8 | 1;
        let _ = parse_scenario(&path, damaged);
    }
}

#[test]
fn bad_maps_are_errors_naming_file_line_and_field() {
    let segment = |left: &str| {
        format!(
            r#"{{"lane_segments": {{"7": {{"id": 7, "lane_type": "VEHICLE", "is_intersection": false,
"left_lane_boundary": {left},
"right_lane_boundary": [{{"x": 0, "y": -1, "z": 0}}, {{"x": 10, "y": -1, "z": 0}}],
"successors": [8]}}}}}}"#
        )
    };
    let ok = segment(r#"[{"x": 0, "y": 1, "z": 0}, {"x": 10, "y": 1, "z": 0}]"#);
    let map = parse_map(Path::new("m.json"), ok.as_bytes()).unwrap();
    assert_eq!(map.lanes.len(), 1);
    assert_eq!(map.successors_outside, 1);
    let lane = &map.lanes[0];
    assert_eq!(lane.centreline.len(), 10);
    for (k, p) in lane.centreline.iter().enumerate() {
        assert!((p[0] - 10.0 * k as f64 / 9.0).abs() < 1e-12 && p[1].abs() < 1e-12);
    }
    assert_eq!(lane.flags, ["vehicle"]);

    for (left, line, field, needle) in [
        (
            r#"[]"#,
            2,
            "lane_segments.7.left_lane_boundary",
            "at least one point",
        ),
        (
            r#"[{"x": 0, "z": 0}]"#,
            2,
            "lane_segments.7.left_lane_boundary[0]",
            "missing field `y`",
        ),
        (
            r#"[{"x": "a", "y": 0}]"#,
            2,
            "lane_segments.7.left_lane_boundary[0].x",
            "invalid type",
        ),
        (
            r#"[{"x": 1e300, "y": 0}]"#,
            2,
            "lane_segments.7.left_lane_boundary",
            "beyond",
        ),
    ] {
        let text = segment(left);
        let (path, row, column, message) =
            parse_err(parse_map(Path::new("m.json"), text.as_bytes()));
        assert_eq!(path, Path::new("m.json"));
        assert_eq!((row, column.as_str()), (line, field), "{left}: {message}");
        assert!(message.contains(needle), "{left}: {message}");
    }
    let (_, row, column, message) =
        parse_err(parse_map(Path::new("m.json"), b"{\"drivable_areas\": {}}"));
    assert_eq!((row, column.as_str()), (1, "(document)"), "{message}");
    assert!(message.contains("lane_segments"), "{message}");
    let (_, row, _, _) = parse_err(parse_map(Path::new("m.json"), b"{\"lane_segments\": {}} x"));
    assert_eq!(row, 1);
}

#[test]
fn a_broken_map_beside_a_good_table_is_an_error() {
    let dir = std::env::temp_dir().join(format!("nest-av2-badmap-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let src = scenario_dirs(&bundled_root().join("val"))
        .unwrap()
        .remove(0);
    std::fs::copy(&src.parquet, dir.join(src.parquet.file_name().unwrap())).unwrap();
    let map = dir.join(src.map.unwrap().file_name().unwrap());
    std::fs::write(&map, b"{\"lane_segments\": [").unwrap();
    let err = Av2::load(&dir, Split::Val, &SampleSpec::av2(), &Av2Options::default()).unwrap_err();
    assert!(
        matches!(&err, DataError::Parse { path, .. } if *path == map),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn centrelines_by_hand() {
    use nest_data::av2::map::{interp_arc, midpoint_line};
    // A straight lane 2 m wide whose boundaries have different vertex counts.
    let left = [[0.0, 1.0, 0.0], [4.0, 1.0, 0.0], [10.0, 1.0, 0.0]];
    let right = [[0.0, -1.0, 0.0], [10.0, -1.0, 0.0]];
    let c = midpoint_line(&left, &right, 6);
    let expected: Vec<[f64; 2]> = (0..6).map(|k| [2.0 * k as f64, 0.0]).collect();
    assert_eq!(c, expected);
    // Cul-de-sac: a one-point boundary is the pivot of the other, unresampled.
    let c = midpoint_line(&[[0.0, 0.0, 0.0]], &[[2.0, 0.0, 0.0], [2.0, 2.0, 0.0]], 10);
    assert_eq!(c, [[1.0, 0.0], [1.0, 1.0]]);
    // Arc length in 3-D: a 3-4-5 rise puts the middle point at half of the 5 m slope.
    let p = interp_arc(&[[0.0, 0.0, 0.0], [3.0, 0.0, 4.0]], 3);
    assert_eq!(p[1], [1.5, 0.0, 2.0]);
    // Repeated vertices are skipped, a zero-length boundary gives copies of its point.
    let p = interp_arc(&[[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [10.0, 0.0, 0.0]], 3);
    assert_eq!(p, [[0.0, 0.0, 0.0], [5.0, 0.0, 0.0], [10.0, 0.0, 0.0]]);
    let p = interp_arc(&[[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]], 2);
    assert_eq!(p, [[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]]);
    assert!(interp_arc(&[], 4).is_empty());
}

#[test]
fn a_table_that_panics_the_parquet_decoder_is_an_error() {
    // Found by the `av2_scenario` fuzz target (a mutation of the bundled test scenario): a
    // dictionary-encoded page without its dictionary makes the parquet crate panic.
    let path = fixture("fuzz_dictionary_page_panic.parquet");
    let (p, row, column, message) = parse_err(read_scenario(&path));
    assert_eq!((p, row, column.as_str()), (path, 0, "(file)"));
    assert!(message.contains("Parquet decoder failed"), "{message}");
}

#[test]
fn a_folder_of_several_scenario_folders_loads_them_all_in_name_order() {
    let dir = std::env::temp_dir().join(format!("nest-av2-many-{}", std::process::id()));
    for split in ["train", "val"] {
        let src = scenario_dirs(&bundled_root().join(split))
            .unwrap()
            .remove(0);
        let sub = dir.join(&src.id);
        std::fs::create_dir_all(&sub).unwrap();
        for f in [src.parquet, src.map.unwrap()] {
            std::fs::copy(&f, sub.join(f.file_name().unwrap())).unwrap();
        }
    }
    let ds = load(&dir, false);
    let ids: Vec<&str> = ds.scenarios().iter().map(|s| s.id.as_str()).collect();
    // 00a0ec58 (val) sorts before 0a0a2bb7 (train).
    assert_eq!(
        ids,
        [
            "00a0ec58-1fb9-4a2b-bfd7-f4e5da7a9eff",
            "0a0a2bb7-c4f4-44cd-958a-9ee15cb34aca"
        ]
    );
    let s = ds.stats();
    assert_eq!(
        (s.scenarios, s.files, s.agents, s.lanes),
        (2, 4, 73 + 40, 63 + 53)
    );
    assert_eq!(ds.len(), 2);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `every_scenario`: the bundled root's four scenarios (train, val, test, the av2-api fixture)
/// together, whatever the split, through the registry as `xtask eval --every-scenario` reads
/// them, with the Argoverse 1 window (the last 20 observed steps, the first 30 future ones).
#[test]
fn every_scenario_reads_the_whole_root_with_any_window() {
    let all = every_scenario_dirs(&bundled_root()).unwrap();
    let ids: Vec<&str> = all.iter().map(|s| &s.id[..8]).collect();
    // Sorted by path: av2-api_fixture/, test/, train/, val/.
    assert_eq!(ids, ["0a1e6f0a", "0a0af725", "0a0a2bb7", "00a0ec58"]);
    assert_eq!(
        every_scenario_dirs(&bundled_root().join("val"))
            .unwrap()
            .len(),
        1
    );
    let empty = std::env::temp_dir().join(format!("nest-av2-none-{}", std::process::id()));
    std::fs::create_dir_all(empty.join("a/b")).unwrap();
    assert!(matches!(
        every_scenario_dirs(&empty),
        Err(DataError::InvalidConfig { field: "path", .. })
    ));
    std::fs::remove_dir_all(&empty).unwrap();
    for split in [Split::Train, Split::Test] {
        let source = Source {
            dataset: "av2".into(),
            path: None,
            fold: None,
            split: split.into(),
            highd: Default::default(),
            av2: Av2Options {
                scored_targets: false,
                every_scenario: true,
            },
            nuscenes: Default::default(),
            ngsim: Default::default(),
            argoverse1: Default::default(),
            commonroad: Default::default(),
        };
        assert_eq!(source.source_files().unwrap().len(), 8, "{split}");
        let spec = SampleSpec {
            history: 20,
            future: 30,
            ..SampleSpec::av2()
        };
        let ds = source.open(&spec).unwrap();
        let samples: Vec<_> = (0..ds.len()).map(|i| ds.get(i).unwrap()).collect();
        assert_eq!(samples.len(), 4);
        // The test scenario has no future; the three others have all 30 steps.
        let with_future = samples
            .iter()
            .filter(|s| s.future_mask.iter().all(|&m| m))
            .count();
        assert_eq!(with_future, 3);
        for s in &samples {
            assert_eq!((s.agents[0].features.len(), s.future.len()), (20, 30));
        }
    }
}
