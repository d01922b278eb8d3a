//! The NGSIM adapters on files in the genuine formats: the `.mat` files of
//! `tests/fixtures/ngsim/`, written by scipy.io.savemat from a hand-designed scenario
//! (`scripts/ngsim_fixtures.py`, which also computes `expected.json` independently), a raw
//! NGSIM trajectory CSV from the same scenario, and small MAT-files assembled here for the
//! error cases.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nest_data::dataset::build_all;
use nest_data::ngsim::csv::{csv_files, vehicle_id_bounds};
use nest_data::ngsim::mat::{NgsimMat, parse_mat};
use nest_data::ngsim::{CsvOptions, CsvSplit, NgsimCsv, TrajLayout, parse_csv};
use nest_data::registry::Source;
use nest_data::{DataError, Dataset, Sample, SampleSpec, Split};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/ngsim")
        .join(name)
}

fn expected() -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(fixture("expected.json")).unwrap()).unwrap()
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("nest-ngsim-{name}-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn mat(name: &str) -> NgsimMat {
    NgsimMat::from_files(&[fixture(name)], Split::Test, &SampleSpec::ngsim()).unwrap()
}

fn close(a: [f64; 2], b: &serde_json::Value, tol: f64) -> bool {
    let b = [b[0].as_f64().unwrap(), b[1].as_f64().unwrap()];
    (a[0] - b[0]).abs() < tol && (a[1] - b[1]).abs() < tol
}

/// The parts of a sample that do not name its file.
fn content(s: &Sample) -> impl PartialEq + std::fmt::Debug + '_ {
    (
        s.frame,
        &s.frames,
        s.transform,
        &s.agents,
        &s.future,
        &s.future_mask,
        s.dropped_agents,
    )
}

/// Checks one file's samples against the script's per-sample values.
fn check_samples(samples: &[Sample], expected: &[serde_json::Value]) {
    assert_eq!(samples.len(), expected.len());
    for (s, e) in samples.iter().zip(expected) {
        let what = format!("sample {}", s.id);
        assert_eq!(
            s.target().id,
            e["vehicle"].as_u64().unwrap().to_string(),
            "{what}"
        );
        assert_eq!(s.frame, e["frame"].as_i64().unwrap(), "{what}");
        assert!(
            s.scene_id
                .ends_with(&format!("/{}", e["dataset"].as_u64().unwrap())),
            "{what}"
        );
        // The current position, metres: exact (it is the frame's origin).
        let hist = s.history_world();
        assert!(close(hist[15].unwrap(), &e["current"], 1e-9), "{what}");
        assert_eq!(
            hist.iter().filter(|p| p.is_some()).count() as u64,
            e["history_valid"].as_u64().unwrap(),
            "{what}"
        );
        // 1 s ahead is future step 5 (every 2nd frame at 10 Hz).
        match (s.future_world()[4], e["one_second"].is_null()) {
            (Some(p), false) => assert!(close(p, &e["one_second"], 1e-4), "{what}"),
            (None, true) => {}
            (got, _) => panic!("{what}: one second ahead {got:?} vs {}", e["one_second"]),
        }
        assert_eq!(
            s.future_mask.iter().filter(|&&m| m).count() as u64,
            e["future_valid"].as_u64().unwrap(),
            "{what}"
        );
        // Every vehicle of CS-LSTM's grid that has a track at the frame is a surrounding agent.
        let ids: Vec<&str> = s.agents.iter().map(|a| a.id.as_str()).collect();
        for g in e["grid_neighbours"].as_array().unwrap() {
            assert!(
                ids.contains(&g.as_u64().unwrap().to_string().as_str()),
                "{what}: grid neighbour {g} missing from {ids:?}"
            );
        }
        // Traffic drives towards +x: the target's local frame is the world's, up to the
        // lane-changing truck's small heading.
        assert!(s.transform.heading.abs() < 0.1, "{what}");
    }
}

#[test]
fn mat_samples_are_the_traj_rows_with_the_scripts_positions() {
    let e = expected();
    let ds = mat("cslstm.mat");
    let s = ds.stats();
    assert_eq!(s.files, 1);
    assert_eq!(s.layouts.get("cs_lstm_47"), Some(&1));
    assert_eq!(s.traj_rows as u64, e["traj_rows"].as_u64().unwrap());
    assert_eq!(s.agents as u64, e["agents"].as_u64().unwrap());
    assert_eq!(
        s.rows_without_track as u64,
        e["mat"]["rows_without_track"].as_u64().unwrap()
    );
    assert_eq!(
        s.rows_frame_not_in_track as u64,
        e["mat"]["rows_frame_not_in_track"].as_u64().unwrap()
    );
    assert_eq!(s.files_without_tracks, 0);
    let samples = build_all(&ds).unwrap();
    assert_eq!(s.samples, samples.len());
    check_samples(&samples, e["mat"]["samples"].as_array().unwrap());
    assert_eq!(ds.scenes().count(), 2);
}

#[test]
fn compressed_uncompressed_and_the_50_column_layout_give_identical_samples() {
    let plain = build_all(&mat("cslstm.mat")).unwrap();
    let zipped = build_all(&mat("cslstm_z.mat")).unwrap();
    let extended_ds = mat("extended_z.mat");
    assert_eq!(extended_ds.stats().layouts.get("extended_50"), Some(&1));
    let extended = build_all(&extended_ds).unwrap();
    assert_eq!(plain.len(), zipped.len());
    assert_eq!(plain.len(), extended.len());
    for ((a, b), c) in plain.iter().zip(&zipped).zip(&extended) {
        assert_eq!(content(a), content(b));
        assert_eq!(content(a), content(c));
    }
    // The 50-column rows carry velocity, acceleration and class.
    let file = parse_mat(
        &fixture("extended_z.mat"),
        &std::fs::read(fixture("extended_z.mat")).unwrap(),
        Split::Test,
    )
    .unwrap();
    assert_eq!(file.layout, Some(TrajLayout::Extended));
    let row = &file.rows[0];
    assert_eq!((row.dataset, row.vehicle, row.class), (1, 1, Some(2)));
    assert_eq!(row.velocity, Some(60.0)); // 6 ft per frame
}

#[test]
fn a_file_without_tracks_is_reported_and_its_tracks_rebuilt_from_traj() {
    let e = expected();
    let ds = mat("traj_only_z.mat");
    let s = ds.stats();
    assert_eq!(s.files_without_tracks, 1);
    assert_eq!(s.agents as u64, e["traj_only"]["agents"].as_u64().unwrap());
    assert_eq!(s.rows_without_track + s.rows_frame_not_in_track, 0);
    let samples = build_all(&ds).unwrap();
    check_samples(&samples, e["traj_only"]["samples"].as_array().unwrap());
    // Reported by inspect, not fatal.
    let source = Source {
        dataset: "ngsim-mat".into(),
        path: Some(fixture("traj_only_z.mat")),
        fold: None,
        split: Split::Test.into(),
        highd: Default::default(),
        av2: Default::default(),
        nuscenes: Default::default(),
        ngsim: CsvOptions::default(),
        argoverse1: Default::default(),
        commonroad: Default::default(),
    };
    let report = source
        .open(&source.default_spec().unwrap())
        .unwrap()
        .inspect("ngsim-mat", Split::Test)
        .unwrap();
    assert_eq!(report.skipped["files_without_tracks_table"], 1);
}

#[test]
fn folders_select_the_split_by_file_name() {
    let dir = temp_dir("folder");
    std::fs::copy(fixture("cslstm.mat"), dir.join("TrainSet.mat")).unwrap();
    std::fs::copy(fixture("extended_z.mat"), dir.join("TestSet.mat")).unwrap();
    let spec = SampleSpec::ngsim();
    let test = NgsimMat::load(&dir, Split::Test, &spec).unwrap();
    assert_eq!(test.stats().layouts.get("extended_50"), Some(&1));
    let train = NgsimMat::load(&dir, Split::Train, &spec).unwrap();
    assert_eq!(train.stats().layouts.get("cs_lstm_47"), Some(&1));
    let err = NgsimMat::load(&dir, Split::Val, &spec)
        .unwrap_err()
        .to_string();
    assert!(err.contains("\"val\"") && err.contains("TrainSet"), "{err}");
    // And through the registry with --path naming the folder.
    let source = Source {
        dataset: "ngsim-mat".into(),
        path: Some(dir.clone()),
        fold: None,
        split: Split::Train.into(),
        highd: Default::default(),
        av2: Default::default(),
        nuscenes: Default::default(),
        ngsim: CsvOptions::default(),
        argoverse1: Default::default(),
        commonroad: Default::default(),
    };
    assert_eq!(
        source.source_files().unwrap(),
        vec![dir.join("TrainSet.mat")]
    );
    let report = source
        .open(&source.default_spec().unwrap())
        .unwrap()
        .inspect("ngsim-mat", Split::Train)
        .unwrap();
    let e = expected();
    assert_eq!(report.agents as u64, e["agents"].as_u64().unwrap());
    assert_eq!(
        report.samples,
        e["mat"]["samples"].as_array().unwrap().len()
    );
    assert_eq!(report.skipped["traj_rows_without_track"], 1);
    std::fs::remove_dir_all(&dir).ok();
}

fn csv_split(split: Split) -> NgsimCsv {
    NgsimCsv::load(
        &fixture("trajectories-fixture.csv"),
        split,
        &SampleSpec::ngsim(),
        &CsvOptions::default(),
    )
    .unwrap()
}

#[test]
fn csv_targets_and_traffic_follow_cs_lstms_rules() {
    let e = expected();
    let c = &e["csv"];
    let bounds = c["vehicle_id_bounds"].as_array().unwrap();
    assert_eq!(
        vehicle_id_bounds(6),
        (bounds[0].as_i64().unwrap(), bounds[1].as_i64().unwrap())
    );
    for split in Split::ALL {
        let ds = csv_split(split);
        let s = ds.stats();
        let x = &c[split.name()];
        assert_eq!(s.samples as u64, x["samples"].as_u64().unwrap(), "{split}");
        assert_eq!(s.agents as u64, x["agents"].as_u64().unwrap(), "{split}");
        assert_eq!(
            s.vehicles_too_short as u64,
            x["vehicles_too_short"].as_u64().unwrap(),
            "{split}"
        );
        let t = &c["traffic"];
        assert_eq!(s.traffic.vehicles as u64, t["vehicles"].as_u64().unwrap());
        assert_eq!(s.traffic.rows as u64, t["rows"].as_u64().unwrap());
        assert_eq!(
            s.traffic.lane_changes as u64,
            t["lane_changes"].as_u64().unwrap()
        );
        assert!((s.traffic.mean_speed - t["mean_speed"].as_f64().unwrap()).abs() < 1e-9);
        assert!(
            (s.traffic.mean_time_headway - t["mean_time_headway"].as_f64().unwrap()).abs() < 1e-9
        );
        assert_eq!(s.duplicate_rows, 0);
        // Every sample has its full 3 s history and at least one future step.
        for sample in build_all(&ds).unwrap() {
            assert!(sample.target().mask.iter().all(|&m| m));
            assert!(sample.future_mask[0]);
            // Vehicle 1 is annotated at frames 100..=184.
            assert!(sample.target().id != "1" || (130..=182).contains(&sample.frame));
        }
    }
    // Vehicle lengths and widths in metres.
    let rec = parse_csv(
        &fixture("trajectories-fixture.csv"),
        &std::fs::read(fixture("trajectories-fixture.csv")).unwrap(),
        Split::Test,
    )
    .unwrap();
    let truck = rec.scenes[0].tracks.iter().find(|t| t.id == "3").unwrap();
    assert!((truck.length.unwrap() - 40.0 * 0.3048).abs() < 1e-12);
    assert!((truck.width.unwrap() - 8.5 * 0.3048).abs() < 1e-12);
}

#[test]
fn csv_and_mat_give_the_same_sample_for_the_same_vehicle_and_frame() {
    let mut by_key: BTreeMap<(String, i64), Sample> = BTreeMap::new();
    for split in Split::ALL {
        for s in build_all(&csv_split(split)).unwrap() {
            by_key.insert((s.target().id.clone(), s.frame), s);
        }
    }
    let mut compared = 0;
    for m in build_all(&mat("cslstm.mat")).unwrap() {
        if !m.scene_id.ends_with("/1") {
            continue;
        }
        if let Some(c) = by_key.get(&(m.target().id.clone(), m.frame)) {
            assert_eq!(content(&m), content(c), "{}", m.id);
            compared += 1;
        } else {
            // Only rows whose history crosses vehicle 5's gap are not CSV targets.
            assert_eq!(m.target().id, "5", "{}", m.id);
            assert!(m.target().mask.iter().any(|&v| !v));
        }
    }
    assert!(compared >= 30, "{compared}");
}

#[test]
fn headerless_whitespace_files_and_location_columns_read_like_the_csv() {
    let text = std::fs::read_to_string(fixture("trajectories-fixture.csv")).unwrap();
    let dir = temp_dir("txt");
    let body: Vec<String> = text
        .lines()
        .skip(1)
        .map(|l| l.replace(',', "   "))
        .collect();
    std::fs::write(
        dir.join("trajectories-0750am-0805am.txt"),
        body.join("\r\n"),
    )
    .unwrap();
    let spec = SampleSpec::ngsim();
    let opts = CsvOptions::default();
    let txt = NgsimCsv::load(&dir, Split::Train, &spec, &opts).unwrap();
    let csv = csv_split(Split::Train);
    let (a, b) = (build_all(&txt).unwrap(), build_all(&csv).unwrap());
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(content(x), content(y));
    }
    assert_eq!(csv_files(&dir).unwrap().len(), 1);

    // The public export's extra columns, a Location column, another case of the names, and
    // exact duplicate rows.
    let mut lines = text.lines();
    let header = lines.next().unwrap().to_ascii_uppercase();
    let mut out = vec![format!("{header},O_Zone,Location")];
    for l in lines {
        out.push(format!("{l},,us-101"));
        out.push(format!("{l},,i-80"));
        out.push(format!("{l},,i-80"));
    }
    let both = dir.join("all.csv");
    std::fs::write(&both, out.join("\n")).unwrap();
    let rec = parse_csv(&both, out.join("\n").as_bytes(), Split::Train).unwrap();
    assert_eq!(rec.scenes.len(), 2);
    assert_eq!(rec.scenes[0].meta.scene_id, "ngsim-csv/all/i-80");
    let rows = expected()["csv"]["traffic"]["rows"].as_u64().unwrap() as usize;
    assert_eq!(rec.duplicate_rows, rows);
    assert_eq!(rec.traffic.rows, 2 * rows);
    let ds = NgsimCsv::load(&both, Split::Train, &spec, &opts).unwrap();
    assert_eq!(ds.len(), 2 * b.len());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn csv_split_by_file_takes_the_last_files_for_test() {
    let dir = temp_dir("files");
    for name in ["a.csv", "b.csv", "c.csv"] {
        std::fs::copy(fixture("trajectories-fixture.csv"), dir.join(name)).unwrap();
    }
    let opts = CsvOptions {
        stride: 10,
        split_by: CsvSplit::File,
    };
    let spec = SampleSpec::ngsim();
    let test = NgsimCsv::load(&dir, Split::Test, &spec, &opts).unwrap();
    assert_eq!(test.stats().files, 1);
    assert_eq!(test.scenes().next().unwrap().meta.scene_id, "ngsim-csv/c");
    assert_eq!(test.stats().agents, 6);
    // Stride 10 frames: current frames first + 30, first + 40, ... of each vehicle.
    let frames: Vec<i64> = build_all(&test)
        .unwrap()
        .iter()
        .filter(|s| s.target().id == "1")
        .map(|s| s.frame)
        .collect();
    assert_eq!(frames, vec![130, 140, 150, 160, 170, 180]);
    // Three files: one each (test = the last ⌈20 %⌉, val = the ⌈10 %⌉ before it).
    let val = NgsimCsv::load(&dir, Split::Val, &spec, &opts).unwrap();
    assert_eq!(val.scenes().next().unwrap().meta.scene_id, "ngsim-csv/b");
    let train = NgsimCsv::load(&dir, Split::Train, &spec, &opts).unwrap();
    assert_eq!(train.stats().files, 1);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn csv_errors_name_file_line_and_column() {
    let text = std::fs::read_to_string(fixture("trajectories-fixture.csv")).unwrap();
    let edit = |line: usize, f: &dyn Fn(&str) -> String| -> String {
        text.lines()
            .enumerate()
            .map(|(i, l)| if i + 1 == line { f(l) } else { l.to_string() })
            .collect::<Vec<_>>()
            .join("\n")
    };
    let field = |l: &str, k: usize, v: &str| {
        let mut f: Vec<String> = l.split(',').map(String::from).collect();
        f[k] = v.to_string();
        f.join(",")
    };
    let path = Path::new("us101.csv");
    let cases: Vec<(String, &str)> = vec![
        (
            edit(7, &|l| field(l, 5, "12.x")),
            "us101.csv:7: column Local_Y",
        ),
        (
            edit(9, &|l| field(l, 10, "7")),
            "us101.csv:9: column v_Class",
        ),
        (
            edit(3, &|l| field(l, 4, "NaN")),
            "us101.csv:3: column Local_X",
        ),
        (
            edit(1, &|l| l.replace("Lane_ID", "Lane")),
            "us101.csv:1: column Lane_ID",
        ),
        (
            format!(
                "{text}{}",
                text.lines().nth(5).unwrap().replace(",18.000,", ",19.000,")
            ),
            "column Frame_ID: vehicle 1 at frame 104 also on line 6",
        ),
        (
            edit(4, &|l| l.split(',').take(4).collect::<Vec<_>>().join(",")),
            "us101.csv:4: column v_Class: field missing",
        ),
    ];
    for (bytes, want) in cases {
        let err = parse_csv(path, bytes.as_bytes(), Split::Test).unwrap_err();
        assert!(matches!(err, DataError::Parse { .. }));
        let msg = err.to_string();
        assert!(msg.contains(want), "{msg} should contain {want}");
    }
    // No input panics: every prefix of the file parses or fails cleanly.
    for cut in (0..text.len()).step_by(97) {
        let _ = parse_csv(path, &text.as_bytes()[..cut], Split::Test);
    }
}

/// A level-5 MAT-file writer for the error cases (little-endian, uncompressed).
mod matw {
    pub enum Value {
        /// `rows × cols` doubles, column-major.
        Matrix(usize, usize, Vec<f64>),
        /// `rows × cols` cells, column-major.
        Cell(usize, usize, Vec<Value>),
    }

    fn element(out: &mut Vec<u8>, ty: u32, data: &[u8]) {
        out.extend(ty.to_le_bytes());
        out.extend((data.len() as u32).to_le_bytes());
        out.extend(data);
        out.resize(out.len() + (8 - data.len() % 8) % 8, 0);
    }

    fn matrix(name: &str, v: &Value) -> Vec<u8> {
        let mut m = Vec::new();
        let (class, rows, cols) = match v {
            Value::Matrix(r, c, _) => (6u32, *r, *c),
            Value::Cell(r, c, _) => (1u32, *r, *c),
        };
        element(
            &mut m,
            6,
            &[class.to_le_bytes(), 0u32.to_le_bytes()].concat(),
        );
        element(
            &mut m,
            5,
            &[(rows as i32).to_le_bytes(), (cols as i32).to_le_bytes()].concat(),
        );
        element(&mut m, 1, name.as_bytes());
        match v {
            Value::Matrix(_, _, data) => {
                let bytes: Vec<u8> = data.iter().flat_map(|x| x.to_le_bytes()).collect();
                element(&mut m, 9, &bytes);
            }
            Value::Cell(_, _, cells) => {
                for c in cells {
                    m.extend(matrix("", c));
                }
            }
        }
        let mut out = Vec::new();
        element(&mut out, 14, &m);
        out
    }

    pub fn file(vars: &[(&str, Value)]) -> Vec<u8> {
        let mut h = b"MATLAB 5.0 MAT-file, Platform: test, written by tests/ngsim.rs".to_vec();
        h.resize(116, b' ');
        h.extend([0u8; 8]);
        h.extend([0x00, 0x01]);
        h.extend(b"IM");
        for (name, v) in vars {
            h.extend(matrix(name, v));
        }
        h
    }
}

/// A 47-column traj with one row (dataset 1, vehicle 1, frame 100) and the given edit.
fn traj47(edit: impl Fn(&mut Vec<f64>)) -> matw::Value {
    let mut row = vec![1.0, 1.0, 100.0, 18.0, 50.0, 2.0, 1.0, 1.0];
    row.extend([0.0; 39]);
    edit(&mut row);
    matw::Value::Matrix(1, row.len(), row)
}

fn track(frames: &[f64]) -> matw::Value {
    let mut data = Vec::new();
    for (k, &f) in frames.iter().enumerate() {
        data.extend([f, 18.0, 50.0 + 6.0 * k as f64]);
    }
    matw::Value::Cell(1, 1, vec![matw::Value::Matrix(3, frames.len(), data)])
}

#[test]
fn mat_errors_name_file_record_and_field() {
    let path = Path::new("TestSet.mat");
    let frames: Vec<f64> = (70..=110).map(f64::from).collect();
    let ok = matw::file(&[("traj", traj47(|_| {})), ("tracks", track(&frames))]);
    let parsed = parse_mat(path, &ok, Split::Test).unwrap();
    assert_eq!(parsed.rows.len(), 1);
    assert_eq!(parsed.scenes[0].tracks[0].x[0], 50.0 * 0.3048);
    assert_eq!(parsed.scenes[0].tracks[0].y[0], -18.0 * 0.3048);

    let cases: Vec<(Vec<u8>, &str)> = vec![
        (
            matw::file(&[
                ("traj", traj47(|r| r[3] = f64::NAN)),
                ("tracks", track(&frames)),
            ]),
            "TestSet.mat:1: column traj column 4 (local x): NaN is not finite",
        ),
        (
            matw::file(&[("traj", traj47(|r| r[1] = 2.5)), ("tracks", track(&frames))]),
            "column traj column 2 (vehicle id): 2.5 is not an integer",
        ),
        (
            matw::file(&[
                ("traj", traj47(|r| r[20] = -3.0)),
                ("tracks", track(&frames)),
            ]),
            "column traj column 21 (grid cell 13): -3 is not a vehicle id",
        ),
        (
            matw::file(&[
                ("traj", traj47(|r| r.truncate(45))),
                ("tracks", track(&frames)),
            ]),
            "variable \"traj\": 45 columns; expected 47",
        ),
        (
            matw::file(&[
                ("traj", traj47(|_| {})),
                ("tracks", track(&[100.0, 102.0, 101.0])),
            ]),
            "TestSet.mat:3: column tracks{1,1} row 1 (frame): frame 101 after 102",
        ),
        (
            matw::file(&[("tracks", track(&frames))]),
            "variable \"traj\": missing",
        ),
        (
            matw::file(&[
                ("traj", traj47(|_| {})),
                ("tracks", matw::Value::Matrix(2, 2, vec![0.0; 4])),
            ]),
            "variable \"tracks\": is a double array of dimensions [2, 2]; expected a 2-D cell array",
        ),
        (
            matw::file(&[
                ("traj", traj47(|_| {})),
                (
                    "tracks",
                    matw::Value::Cell(1, 1, vec![matw::Value::Matrix(2, 1, vec![100.0, 1.0])]),
                ),
            ]),
            "column tracks{1,1} cell: dimensions [2, 1]",
        ),
    ];
    for (bytes, want) in cases {
        let msg = parse_mat(path, &bytes, Split::Test)
            .unwrap_err()
            .to_string();
        assert!(msg.contains(want), "{msg} should contain {want}");
    }

    // v7.3 (HDF5) files are recognised.
    let mut v73 = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 HDF5 schema 1.00 .".to_vec();
    v73.resize(512, b' ');
    v73.extend(b"\x89HDF\r\n\x1a\n");
    v73.resize(2048, 0);
    let msg = parse_mat(path, &v73, Split::Test).unwrap_err().to_string();
    assert!(
        msg.starts_with("TestSet.mat: byte 0: header:") && msg.contains("v7.3 MAT-file (HDF5)"),
        "{msg}"
    );
}

#[test]
fn no_prefix_or_byte_flip_of_the_fixtures_panics() {
    for name in [
        "cslstm_z.mat",
        "extended_z.mat",
        "cslstm.mat",
        "traj_only_z.mat",
    ] {
        let bytes = std::fs::read(fixture(name)).unwrap();
        let step = (bytes.len() / 400).max(1);
        for cut in (0..bytes.len()).step_by(step) {
            let _ = parse_mat(Path::new(name), &bytes[..cut], Split::Test);
        }
        for i in (0..bytes.len()).step_by(step) {
            let mut b = bytes.clone();
            b[i] ^= 0xA5;
            if let Ok(file) = parse_mat(Path::new(name), &b, Split::Test) {
                let ds = NgsimMat::from_parsed(vec![file], &SampleSpec::ngsim()).unwrap();
                for k in 0..ds.len().min(3) {
                    let _ = ds.get(k);
                }
            }
        }
        // A cut inside the data is an error, not an empty file.
        let err = parse_mat(Path::new(name), &bytes[..bytes.len() - 9], Split::Test);
        assert!(err.is_err(), "{name}");
    }
}

#[test]
fn csv_split_all_takes_every_vehicle_of_every_file() {
    // `all` is the union of the three vehicle-id parts: every vehicle a target.
    let parts: usize = Split::ALL.iter().map(|&s| csv_split(s).len()).sum();
    let agents: usize = Split::ALL
        .iter()
        .map(|&s| csv_split(s).stats().agents)
        .sum();
    let all = NgsimCsv::load_all(
        &fixture("trajectories-fixture.csv"),
        &SampleSpec::ngsim(),
        &CsvOptions::default(),
    )
    .unwrap();
    assert_eq!(all.len(), parts);
    assert_eq!(all.stats().agents, agents);
    assert!(all.scenes().all(|s| s.meta.split == Split::Test));
    // Through the registry, with the file rule too (all files, not the split's share).
    for split_by in [CsvSplit::VehicleId, CsvSplit::File] {
        let source = Source {
            dataset: "ngsim-csv".into(),
            path: Some(fixture("trajectories-fixture.csv")),
            fold: None,
            split: nest_data::Selection::All,
            highd: Default::default(),
            av2: Default::default(),
            nuscenes: Default::default(),
            ngsim: CsvOptions {
                stride: 1,
                split_by,
            },
            argoverse1: Default::default(),
            commonroad: Default::default(),
        };
        assert_eq!(source.source_files().unwrap().len(), 1);
        assert_eq!(source.open(&SampleSpec::ngsim()).unwrap().len(), parts);
    }
    // Stride 4 frames keeps the current frames 0, 4, 8, ... frames after each track's first.
    let strided = NgsimCsv::load_all(
        &fixture("trajectories-fixture.csv"),
        &SampleSpec::ngsim(),
        &CsvOptions {
            stride: 4,
            split_by: CsvSplit::VehicleId,
        },
    )
    .unwrap();
    let first: BTreeMap<String, i64> = all
        .scenes()
        .flat_map(|s| s.tracks.iter())
        .map(|t| (t.id.clone(), t.frames[0]))
        .collect();
    let key = |s: &Sample| (s.target().id.clone(), s.frame);
    let want: Vec<(String, i64)> = build_all(&all)
        .unwrap()
        .iter()
        .map(key)
        .filter(|(id, c)| (c - first[id] - 30) % 4 == 0)
        .collect();
    let got: Vec<(String, i64)> = build_all(&strided).unwrap().iter().map(key).collect();
    assert!(!got.is_empty() && got.len() < parts);
    assert_eq!(got, want);
}
