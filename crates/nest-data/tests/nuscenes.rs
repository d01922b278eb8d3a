//! The nuScenes adapter on a hand-built dataroot in the genuine v1.0 schema
//! (`tests/fixtures/nuscenes`, written by `scripts/nuscenes_fixture.py`), checked against what the
//! real nuscenes-devkit 1.2.0 computes on the same files (`scripts/nuscenes_golden.py` →
//! `tests/golden/nuscenes_devkit.json`): the prediction split and its order, the history and
//! future windows of `PredictHelper` in the global and the agent frame, speeds, accelerations,
//! heading change rates and yaws, the lanes and lane connectors discretised by
//! `arcline_path_utils.discretize_lane`, the lanes in the map extent and the neighbours. Then the
//! optional files, and errors naming file, record and field.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use nest_data::nuscenes::{MapExpansion, Nuscenes, NuscenesOptions, discretize_lane};
use nest_data::sample::{FEAT_AX, FEAT_AY, FEAT_COS, FEAT_SIN, FEAT_VX, FEAT_VY};
use nest_data::{AgentClass, DataError, Dataset, SampleSpec, Split};
use serde_json::Value;

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/nuscenes")
}

fn golden() -> Value {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/nuscenes_devkit.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn load(root: &Path, split: Split) -> nest_data::Result<Nuscenes> {
    Nuscenes::load(
        root,
        split,
        &SampleSpec::nuscenes(),
        &NuscenesOptions::default(),
    )
}

fn xy(v: &Value) -> [f64; 2] {
    [v[0].as_f64().unwrap(), v[1].as_f64().unwrap()]
}

fn points(v: &Value) -> Vec<[f64; 2]> {
    v.as_array().unwrap().iter().map(xy).collect()
}

/// Both splits with their devkit names, and the golden targets by token.
fn datasets() -> Vec<(Nuscenes, &'static str)> {
    vec![
        (load(&fixture(), Split::Train).unwrap(), "mini_train"),
        (load(&fixture(), Split::Test).unwrap(), "mini_val"),
    ]
}

fn golden_target<'a>(g: &'a Value, token: &str) -> &'a Value {
    g["targets"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["token"] == token)
        .unwrap()
}

/// Positions in the target frame (f32) come back to world metres within 1e-4 m.
const F32_M: f64 = 1e-4;

#[test]
fn the_split_is_the_devkits_prediction_split_in_its_order() {
    let g = golden();
    for (ds, name) in datasets() {
        let ours: Vec<&str> = (0..ds.len()).map(|i| ds.token(i).unwrap()).collect();
        let resolved: Vec<&str> = g["splits"][name]["resolved"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap())
            .collect();
        assert_eq!(ours, resolved, "{name}");
        // The devkit also lists the targets of scene-0796, which is not in the tables.
        let all = g["splits"][name]["all"].as_array().unwrap().len();
        assert_eq!(
            ds.stats().skipped["split_scenes_not_in_tables"],
            usize::from(all > resolved.len()),
            "{name}"
        );
        assert_eq!(ds.stats().skipped["targets_unresolved"], 0);
    }
}

#[test]
fn windows_equal_the_devkit_past_and_future_in_both_frames() {
    let g = golden();
    let mut checked = 0;
    for (ds, _) in datasets() {
        for i in 0..ds.len() {
            let s = ds.get(i).unwrap();
            let t = golden_target(&g, ds.token(i).unwrap());
            assert_eq!(s.target().id, t["instance"].as_str().unwrap());
            assert_eq!(s.frame, t["timestamp"].as_i64().unwrap());
            // History: the observed steps before the current one, newest first, are the
            // devkit's past (get_past_for_agent, 2 s).
            let hist = s.history_world();
            let current = hist[4].unwrap();
            let cur = xy(&t["translation"]);
            assert!((current[0] - cur[0]).abs() < 1e-9 && (current[1] - cur[1]).abs() < 1e-9);
            let past: Vec<[f64; 2]> = hist[..4].iter().rev().flatten().copied().collect();
            let dev_past = points(&t["past_global"]);
            assert_eq!(past.len(), dev_past.len(), "{}", t["token"]);
            for (a, b) in past.iter().zip(&dev_past) {
                assert!((a[0] - b[0]).abs() < F32_M && (a[1] - b[1]).abs() < F32_M);
            }
            // Future: the observed future steps in order are get_future_for_agent (6 s).
            let future: Vec<[f64; 2]> = s.future_world().into_iter().flatten().collect();
            let dev_future = points(&t["future_global"]);
            assert_eq!(future.len(), dev_future.len(), "{}", t["token"]);
            for (a, b) in future.iter().zip(&dev_future) {
                assert!((a[0] - b[0]).abs() < F32_M && (a[1] - b[1]).abs() < F32_M);
            }
            // The fixture has no gap in any future: the mask is a prefix.
            let n = dev_future.len();
            assert!(
                s.future_mask[..n].iter().all(|&m| m) && s.future_mask[n..].iter().all(|&m| !m)
            );
            // In the agent frame the devkit puts the heading along +y and the right side along
            // +x: (x_devkit, y_devkit) = (-y_ours, x_ours).
            let dev_local = points(&t["future_agent"]);
            let ours_local: Vec<[f32; 2]> = s
                .future
                .iter()
                .zip(&s.future_mask)
                .filter(|(_, m)| **m)
                .map(|(p, _)| *p)
                .collect();
            for (a, b) in ours_local.iter().zip(&dev_local) {
                assert!((f64::from(-a[1]) - b[0]).abs() < F32_M);
                assert!((f64::from(a[0]) - b[1]).abs() < F32_M);
            }
            let dev_past_local = points(&t["past_agent"]);
            let target = s.target();
            let past_local: Vec<[f32; 2]> = (0..4)
                .rev()
                .filter(|&k| target.mask[k])
                .map(|k| [target.features[k][0], target.features[k][1]])
                .collect();
            assert_eq!(past_local.len(), dev_past_local.len());
            for (a, b) in past_local.iter().zip(&dev_past_local) {
                assert!((f64::from(-a[1]) - b[0]).abs() < F32_M);
                assert!((f64::from(a[0]) - b[1]).abs() < F32_M);
            }
            checked += 1;
        }
    }
    assert_eq!(checked, g["targets"].as_array().unwrap().len());
}

#[test]
fn headings_speeds_and_accelerations_agree_with_the_devkit() {
    let g = golden();
    let mut with_velocity = 0;
    for (ds, _) in datasets() {
        for i in 0..ds.len() {
            let s = ds.get(i).unwrap();
            let t = golden_target(&g, ds.token(i).unwrap());
            // The target frame's x axis is the yaw of the rotation quaternion.
            let yaw = t["yaw"].as_f64().unwrap();
            let d = (s.transform.heading - yaw).rem_euclid(std::f64::consts::TAU);
            assert!(d < 1e-12 || std::f64::consts::TAU - d < 1e-12);
            let f = s.target().features[4];
            let m = &s.target().mask;
            let speed = f64::from(f[FEAT_VX]).hypot(f64::from(f[FEAT_VY]));
            if !m[3] {
                // No previous step in the window: nothing to difference (the devkit uses an
                // annotation up to 1.5 s back; nest-data never differences across a gap).
                assert_eq!(speed, 0.0);
                continue;
            }
            with_velocity += 1;
            let dev_speed = t["velocity"].as_f64().unwrap();
            assert!(
                (speed - dev_speed).abs() < 1e-5 * dev_speed.max(1.0),
                "{speed} {dev_speed}"
            );
            // Heading change rate: the previous step's heading relative to the current one.
            let prev = s.target().features[3];
            let dyaw = -f64::from(prev[FEAT_SIN]).atan2(f64::from(prev[FEAT_COS]));
            let dt = (s.frames[4] - s.frames[3]) as f64 / 1e6;
            let rate = t["heading_change_rate"].as_f64().unwrap();
            assert!((dyaw / dt - rate).abs() < 1e-5, "{} {rate}", dyaw / dt);
            // On straight lines the devkit's change of speed is the acceleration along the
            // heading (the fixture's kinds of motion are in fixture.json).
            if m[2] && t["motion"] != "circle" {
                let acc = t["acceleration"].as_f64().unwrap();
                assert!(
                    (f64::from(f[FEAT_AX]) - acc).abs() < 1e-4,
                    "{} {acc}",
                    f[FEAT_AX]
                );
                assert!(f64::from(f[FEAT_AY]).abs() < 1e-4);
            }
        }
    }
    assert!(with_velocity >= 8, "{with_velocity}");
}

#[test]
fn lanes_are_the_devkits_discretisation() {
    let g = golden();
    let path = fixture().join("maps/expansion/singapore-onenorth.json");
    let map = MapExpansion::parse(&path, &std::fs::read(&path).unwrap()).unwrap();
    let lanes = map.lanes(1.0);
    assert_eq!(lanes.records, 10);
    assert_eq!(lanes.without_arcline_path, 1);
    let mut compared = 0;
    for (token, dev) in g["lanes"].as_object().unwrap() {
        let paths = map.arcline_path_3.get(token).cloned().unwrap_or_default();
        for (res, key) in [(1.0, "poses_1m"), (0.5, "poses_05m")] {
            let ours = discretize_lane(&paths, res);
            let theirs = dev[key].as_array().unwrap();
            assert_eq!(ours.len(), theirs.len(), "{token} at {res} m");
            for (a, b) in ours.iter().zip(theirs) {
                let b: Vec<f64> = b
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_f64().unwrap())
                    .collect();
                assert!(
                    (a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9,
                    "{token}"
                );
                let d = (a[2] - b[2]).rem_euclid(std::f64::consts::TAU);
                assert!(
                    d < 1e-9 || std::f64::consts::TAU - d < 1e-9,
                    "{token}: {a:?} {b:?}"
                );
            }
            compared += ours.len();
        }
        let lane = lanes.lanes.iter().find(|l| &l.id == token);
        match lane {
            Some(lane) => {
                assert_eq!(
                    lane.centreline.len(),
                    dev["poses_1m"].as_array().unwrap().len()
                );
                let outgoing: Vec<&str> = dev["outgoing"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_str().unwrap())
                    .collect();
                assert_eq!(lane.successors, outgoing);
            }
            None => assert!(dev["poses_1m"].as_array().unwrap().is_empty(), "{token}"),
        }
    }
    assert!(compared > 500, "{compared}");
}

#[test]
fn lanes_in_the_map_extent_and_neighbours_follow_the_protocol() {
    let g = golden();
    for (ds, _) in datasets() {
        for i in 0..ds.len() {
            let s = ds.get(i).unwrap();
            let t = golden_target(&g, ds.token(i).unwrap());
            let mut ids: Vec<&str> = s.lanes.iter().map(|l| l.id.as_str()).collect();
            ids.sort_unstable();
            let expected: Vec<&str> = t["lanes_in_extent"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_str().unwrap())
                .collect();
            assert_eq!(ids, expected, "{}", t["token"]);
            assert_eq!(s.dropped_lanes, 0);
            for lane in &s.lanes {
                assert_eq!(lane.points.len(), 20);
                for p in &lane.points {
                    assert!((-20.0 - 1e-3..=80.0 + 1e-3).contains(&p[0]), "{p:?}");
                    assert!(p[1].abs() <= 50.0 + 1e-3, "{p:?}");
                }
            }
            let neighbours: Vec<&str> = s.agents[1..].iter().map(|a| a.id.as_str()).collect();
            let expected: Vec<&str> = t["neighbours"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_str().unwrap())
                .collect();
            assert_eq!(neighbours, expected, "{}", t["token"]);
        }
    }
}

#[test]
fn classes_counts_and_frames() {
    let ds = load(&fixture(), Split::Train).unwrap();
    let st = ds.stats();
    assert_eq!(
        (st.version.as_str(), st.devkit_split.as_str()),
        ("v1.0-mini", "mini_train")
    );
    assert_eq!(st.scenes, 2);
    // scene-0061: 6 instances less the traffic cone; scene-0553: 2.
    assert_eq!(st.agents, 7);
    assert_eq!(st.skipped["instances_not_agents"], 1);
    assert_eq!(st.lanes, 10);
    let classes: Vec<(String, AgentClass)> = ds
        .scenes()
        .flat_map(|s| s.tracks.iter().map(|t| (t.id.clone(), t.class)))
        .collect();
    let count = |c: AgentClass| classes.iter().filter(|(_, k)| *k == c).count();
    assert_eq!(count(AgentClass::Vehicle), 4); // car_a, truck_b, far_f, car_g
    assert_eq!(count(AgentClass::Pedestrian), 2);
    assert_eq!(count(AgentClass::Cyclist), 1);
    assert_eq!(count(AgentClass::Other), 0);
    // Frames are keyframe timestamps; steps outside the scene are 0.5 s apart.
    let s = ds.get(1).unwrap(); // car_a at the scene's first sample
    assert_eq!(s.target().mask, vec![false, false, false, false, true]);
    assert!(s.frames[..5].windows(2).all(|w| w[1] - w[0] == 500_000));
    assert_eq!(s.dt, 0.5);
}

/// A copy of the fixture to break.
fn copy_fixture(name: &str) -> PathBuf {
    fn copy(from: &Path, to: &Path) {
        std::fs::create_dir_all(to).unwrap();
        for e in std::fs::read_dir(from).unwrap() {
            let e = e.unwrap();
            let target = to.join(e.file_name());
            if e.file_type().unwrap().is_dir() {
                copy(&e.path(), &target);
            } else {
                std::fs::copy(e.path(), target).unwrap();
            }
        }
    }
    let dir = std::env::temp_dir().join(format!("nest-nuscenes-{name}-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    copy(&fixture(), &dir);
    dir
}

#[test]
fn missing_optional_files_are_reported_not_fatal() {
    let dir = copy_fixture("optional");
    std::fs::remove_file(dir.join("maps/expansion/singapore-onenorth.json")).unwrap();
    let ds = load(&dir, Split::Train).unwrap();
    assert_eq!(ds.len(), 9);
    assert!((0..ds.len()).all(|i| ds.get(i).unwrap().lanes.is_empty()));
    assert_eq!(ds.stats().skipped["scenes_without_map"], 2);
    assert_eq!(ds.stats().missing_files.len(), 2);
    assert!(
        ds.stats()
            .missing_files
            .iter()
            .any(|f| f.ends_with("singapore-onenorth.json"))
    );

    std::fs::remove_file(dir.join("v1.0-mini/log.json")).unwrap();
    let ds = load(&dir, Split::Test).unwrap();
    assert_eq!(ds.len(), 2);
    assert!(
        ds.stats()
            .missing_files
            .iter()
            .any(|f| f.ends_with("log.json"))
    );
    assert_eq!(ds.stats().skipped["scenes_without_map"], 1);

    // The split file is required.
    std::fs::remove_file(dir.join("maps/prediction/prediction_scenes.json")).unwrap();
    match load(&dir, Split::Test) {
        Err(DataError::Io { path, .. }) => assert!(path.ends_with("prediction_scenes.json")),
        other => panic!("{other:?}"),
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn versions_and_splits() {
    // The table folder itself is accepted as the path.
    let ds = load(&fixture().join("v1.0-mini"), Split::Test).unwrap();
    assert_eq!(ds.len(), 2);
    // v1.0-mini has no validation split.
    assert!(matches!(
        load(&fixture(), Split::Val),
        Err(DataError::InvalidConfig { field: "split", .. })
    ));
    let opts = NuscenesOptions {
        version: Some("v1.0-trainval".into()),
        ..NuscenesOptions::default()
    };
    assert!(matches!(
        Nuscenes::load(&fixture(), Split::Train, &SampleSpec::nuscenes(), &opts),
        Err(DataError::InvalidConfig { field: "path", .. })
    ));
    // The bundled scene lists are the devkit's sizes.
    use nest_data::nuscenes::split_scenes;
    assert_eq!(split_scenes("train").unwrap().len(), 500);
    assert_eq!(split_scenes("train_val").unwrap().len(), 200);
    assert_eq!(split_scenes("val").unwrap().len(), 150);
    assert_eq!(split_scenes("mini_train").unwrap()[0], "scene-0061");
}

/// Rewrites one file of a copy of the fixture, loads it and returns the error.
fn broken(name: &str, file: &str, edit: impl Fn(&mut Value)) -> DataError {
    let dir = copy_fixture(name);
    let path = dir.join(file);
    let mut v: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    edit(&mut v);
    std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
    let err = load(&dir, Split::Train).unwrap_err();
    std::fs::remove_dir_all(&dir).ok();
    err
}

fn record_error(e: &DataError) -> (String, String, String) {
    match e {
        DataError::Record {
            path,
            record,
            field,
            ..
        } => (
            path.file_name().unwrap().to_string_lossy().into_owned(),
            record.clone(),
            field.clone(),
        ),
        other => panic!("{other:?}"),
    }
}

#[test]
fn bad_records_name_file_record_and_field() {
    let ann = "v1.0-mini/sample_annotation.json";
    let e = broken("type", ann, |v| v[12]["translation"][1] = "north".into());
    assert_eq!(
        record_error(&e),
        (
            "sample_annotation.json".into(),
            "record 13".into(),
            "translation[1]".into()
        )
    );
    let e = broken("missing", ann, |v| {
        v[3].as_object_mut().unwrap().remove("rotation");
    });
    assert_eq!(record_error(&e).1, "record 4");
    assert_eq!(record_error(&e).2, "rotation");
    let e = broken("zero-quaternion", ann, |v| {
        v[5]["rotation"] = serde_json::json!([0, 0, 0, 0])
    });
    assert!(record_error(&e).1.starts_with("record 6 (token"));
    assert_eq!(record_error(&e).2, "rotation");
    let e = broken("instance", ann, |v| v[7]["instance_token"] = "nope".into());
    assert_eq!(record_error(&e).2, "instance_token");
    let e = broken("twice", ann, |v| {
        let copy = {
            let mut c = v[0].clone();
            c["token"] = "0000000000000000000000000000dup1".into();
            c
        };
        v.as_array_mut().unwrap().push(copy);
    });
    assert!(e.to_string().contains("annotated twice"), "{e}");
    let e = broken("dup-token", "v1.0-mini/sample.json", |v| {
        let t = v[0]["token"].clone();
        v[1]["token"] = t;
    });
    let (file, record, field) = record_error(&e);
    assert_eq!((file.as_str(), field.as_str()), ("sample.json", "token"));
    assert!(record.starts_with("record 2 (token"), "{record}");
    let e = broken("location", "v1.0-mini/log.json", |v| {
        v[0]["location"] = "../../etc".into()
    });
    assert_eq!(record_error(&e).2, "location");
    let e = broken(
        "prediction",
        "maps/prediction/prediction_scenes.json",
        |v| {
            v["scene-0061"][2] = "no-underscore".into();
        },
    );
    assert_eq!(
        record_error(&e),
        (
            "prediction_scenes.json".into(),
            "scene-0061 [2]".into(),
            "instance_sample".into()
        )
    );
    let e = broken("radius", "maps/expansion/singapore-onenorth.json", |v| {
        v["arcline_path_3"]["lane_main"][0]["radius"] = (-3.0).into();
    });
    assert_eq!(
        record_error(&e),
        (
            "singapore-onenorth.json".into(),
            "arcline_path_3 \"lane_main\" [0]".into(),
            "radius".into()
        )
    );
    let e = broken("shape", "maps/expansion/singapore-onenorth.json", |v| {
        v["arcline_path_3"]["connector_left"][0]["shape"] = "LXL".into();
    });
    assert_eq!(record_error(&e).2, "shape");
    let e = broken(
        "no-arcline",
        "maps/expansion/singapore-onenorth.json",
        |v| {
            v.as_object_mut().unwrap().remove("arcline_path_3");
        },
    );
    assert_eq!(record_error(&e).2, "arcline_path_3");
    // A syntax error names the line and column.
    let dir = copy_fixture("syntax");
    std::fs::write(
        dir.join("v1.0-mini/scene.json"),
        "[\n {\"token\": \"a\",,}\n]",
    )
    .unwrap();
    let e = load(&dir, Split::Train).unwrap_err();
    std::fs::remove_dir_all(&dir).ok();
    assert_eq!(record_error(&e).1, "record 1 at line 2 column 16", "{e}");
}

#[test]
fn truncated_files_are_errors_not_panics() {
    let dir = copy_fixture("truncated");
    for file in [
        "v1.0-mini/sample_annotation.json",
        "v1.0-mini/sample.json",
        "v1.0-mini/scene.json",
        "maps/expansion/singapore-onenorth.json",
        "maps/prediction/prediction_scenes.json",
    ] {
        let path = dir.join(file);
        let bytes = std::fs::read(&path).unwrap();
        for cut in (1..bytes.len()).step_by(bytes.len() / 23 + 1) {
            std::fs::write(&path, &bytes[..cut]).unwrap();
            assert!(load(&dir, Split::Train).is_err(), "{file} cut at {cut}");
        }
        std::fs::write(&path, &bytes).unwrap();
    }
    std::fs::remove_dir_all(&dir).ok();
}
