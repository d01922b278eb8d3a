//! Argoverse 1.1 forecasting sequences: the hand-designed fixtures of
//! `scripts/argoverse1_fixtures.py` (`tests/fixtures/argoverse1/`, the released layout, a
//! numbered folder, one defect per file in `bad/`) load under the protocol with the positions
//! the script wrote; every defect is an error naming file, line and column. With
//! `NEST_ARGOVERSE1` naming the folder of the 3,900 public sequences, the real files are
//! checked against `data/argoverse1/SHA256SUMS` and loaded whole.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use nest_data::argoverse1::{
    Argoverse1, Argoverse1Options, Layout, numbered_split, parse_sequence, read_sequence,
    sequence_files,
};
use nest_data::registry::Source;
use nest_data::sample::{FEAT_VX, FEAT_VY, FEAT_X, FEAT_Y};
use nest_data::{DataError, Dataset, SampleSpec, Split};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/argoverse1"
    ))
    .join(name)
}

const AGENT: &str = "00000000-0000-0000-0000-000000000001";
const AV: &str = "00000000-0000-0000-0000-000000000000";

fn load(dir: &Path, split: Split, extra: bool) -> Argoverse1 {
    Argoverse1::load(
        dir,
        split,
        &SampleSpec::argoverse1(),
        &Argoverse1Options {
            extra_targets: extra,
        },
    )
    .unwrap()
}

/// The script's scene of file `n`: the agent at `(x0 + k, y0)` at step `k` (10 m/s).
fn origin(n: u32) -> [f64; 2] {
    [2000.0 + 10.0 * f64::from(n), 1000.0 + 5.0 * f64::from(n)]
}

#[test]
fn the_agent_is_the_target_with_20_observed_and_30_future_steps() {
    let ds = load(&fixture("released"), Split::Train, false);
    assert_eq!(ds.layout(), Layout::Released);
    assert_eq!(ds.len(), 2);
    for (i, n) in [1u32, 2].into_iter().enumerate() {
        let s = ds.get(i).unwrap();
        assert_eq!(s.id, format!("{n}/19/{AGENT}"));
        assert_eq!(s.frame, 19);
        let [x0, y0] = origin(n);
        let hist = s.history_world();
        assert_eq!(hist.len(), 20);
        for (k, p) in hist.iter().enumerate() {
            let p = p.unwrap();
            assert!((p[0] - (x0 + k as f64)).abs() < 1e-3 && (p[1] - y0).abs() < 1e-3);
        }
        let fut = s.future_world();
        assert_eq!(fut.len(), 30);
        for (j, p) in fut.iter().enumerate() {
            let p = p.unwrap();
            assert!((p[0] - (x0 + 20.0 + j as f64)).abs() < 1e-3, "{p:?}");
        }
        // The target frame: origin at the current position, x along the heading (+x here).
        let cur = s.target().features[19];
        assert!(cur[FEAT_X].abs() < 1e-4 && cur[FEAT_Y].abs() < 1e-4);
        assert!((cur[FEAT_VX] - 10.0).abs() < 1e-3 && cur[FEAT_VY].abs() < 1e-3);
        // Every other track is a neighbour as observed up to the current step: the AV, the
        // parked car, the late one (from step 10) and the one that left after step 14.
        assert_eq!(s.agents.len(), 5);
        let gone = s
            .agents
            .iter()
            .find(|a| a.id.ends_with("0004"))
            .expect("the track that left is a neighbour");
        assert_eq!(gone.mask.iter().filter(|&&m| m).count(), 15);
        let late = s.agents.iter().find(|a| a.id.ends_with("0003")).unwrap();
        assert_eq!(late.mask.iter().filter(|&&m| m).count(), 10);
    }
    let st = ds.stats();
    assert_eq!((st.sequences, st.samples, st.extra_targets), (2, 2, 0));
    // Per sequence: the AV and the parked car are fully tracked, two tracks are not.
    assert_eq!((st.tracks_not_full, st.extra_targets_still), (4, 2));
    assert_eq!(st.cities.get("PIT"), Some(&2));
    assert_eq!(st.sequences_off_rate, 0);
}

#[test]
fn extra_targets_are_the_moving_fully_tracked_others() {
    let ds = load(&fixture("released"), Split::Train, true);
    assert_eq!(ds.len(), 4);
    let ids: Vec<String> = (0..4).map(|i| ds.get(i).unwrap().id).collect();
    assert_eq!(
        ids,
        [
            format!("1/19/{AGENT}"),
            format!("1/19/{AV}"),
            format!("2/19/{AGENT}"),
            format!("2/19/{AV}")
        ]
    );
    let st = ds.stats();
    // The parked car is fully tracked but still: counted, not a target.
    assert_eq!((st.extra_targets, st.extra_targets_still), (2, 2));
}

#[test]
fn a_test_sequence_has_its_observed_steps_only() {
    let ds = load(&fixture("released"), Split::Test, true);
    assert_eq!(ds.len(), 1);
    let s = ds.get(0).unwrap();
    assert!(s.future_mask.iter().all(|&m| !m));
    assert_eq!(s.history_world().iter().filter(|p| p.is_some()).count(), 20);
    let st = ds.stats();
    assert_eq!((st.samples_without_future, st.extra_targets), (1, 0));
    let seq = read_sequence(&fixture("released/test_obs/data/4.csv")).unwrap();
    assert_eq!(seq.steps, 20);
    assert!(!seq.has_future());
}

#[test]
fn a_numbered_folder_is_split_by_sequence_number() {
    assert_eq!(numbered_split(1), Split::Train);
    assert_eq!(numbered_split(2800), Split::Train);
    assert_eq!(numbered_split(2801), Split::Val);
    assert_eq!(numbered_split(3200), Split::Val);
    assert_eq!(numbered_split(3201), Split::Test);
    let names = |split| -> Vec<String> {
        let (files, layout) = sequence_files(&fixture("numbered"), split).unwrap();
        assert_eq!(layout, Layout::Numbered);
        files
            .iter()
            .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
            .collect()
    };
    // Sorted by number, not by name ("5" after "2800" by name).
    assert_eq!(names(Split::Train), ["5.csv", "2800.csv"]);
    assert_eq!(names(Split::Val), ["2801.csv"]);
    assert_eq!(names(Split::Test), ["3201.csv"]);
    let ds = load(&fixture("numbered"), Split::Train, false);
    assert_eq!(ds.stats().cities.get("MIA"), Some(&2));
    let err = sequence_files(&fixture("misnamed"), Split::Train).unwrap_err();
    assert!(matches!(err, DataError::InvalidConfig { .. }));
    assert!(err.to_string().contains("sequence_b.csv"), "{err}");
}

#[test]
fn the_registry_opens_and_inspects_argoverse1() {
    let source = |path: Option<PathBuf>, split: Split| Source {
        dataset: "argoverse1".into(),
        path,
        fold: None,
        split: split.into(),
        highd: Default::default(),
        av2: Default::default(),
        nuscenes: Default::default(),
        ngsim: Default::default(),
        argoverse1: Argoverse1Options {
            extra_targets: true,
        },
        commonroad: Default::default(),
    };
    let s = source(Some(fixture("released")), Split::Train);
    let spec = s.default_spec().unwrap();
    assert_eq!(spec, SampleSpec::argoverse1());
    let (samples, _) = s.samples(&spec, None).unwrap();
    assert_eq!(samples.len(), 4);
    assert_eq!(s.source_files().unwrap().len(), 2);
    let report = s
        .open(&spec)
        .unwrap()
        .inspect("argoverse1", Split::Train)
        .unwrap();
    assert_eq!((report.files, report.samples, report.agents), (2, 4, 10));
    assert_eq!(report.counts.get("extra_targets_still"), Some(&2));
    let err = source(None, Split::Train).open(&spec).unwrap_err();
    assert!(err.to_string().contains("needs --path"), "{err}");
}

#[test]
fn a_spec_other_than_the_protocols_is_refused() {
    let opts = Argoverse1Options::default();
    let dir = fixture("released");
    let five_hz = SampleSpec {
        rate_hz: 5.0,
        ..SampleSpec::argoverse1()
    };
    let err = Argoverse1::load(&dir, Split::Train, &five_hz, &opts).unwrap_err();
    assert!(err.to_string().contains("10 Hz"), "{err}");
    let long = SampleSpec {
        history: 21,
        ..SampleSpec::argoverse1()
    };
    let err = Argoverse1::load(&dir, Split::Train, &long, &opts).unwrap_err();
    assert!(err.to_string().contains("20 observed"), "{err}");
    // A shorter window of the same sequence is fine (the last 8 observed, the next 12).
    let short = SampleSpec {
        history: 8,
        future: 12,
        ..SampleSpec::argoverse1()
    };
    let s = Argoverse1::load(&dir, Split::Train, &short, &opts)
        .unwrap()
        .get(0)
        .unwrap();
    let [x0, _] = origin(1);
    assert!((s.history_world()[0].unwrap()[0] - (x0 + 12.0)).abs() < 1e-3);
    assert_eq!(s.future_world().len(), 12);
}

/// `(file, line, column, part of the message)` of every defect of `bad/`.
const DEFECTS: [(&str, usize, &str, &str); 15] = [
    ("five_hz.csv", 206, "TIMESTAMP", "not a 10 Hz sequence"),
    ("milliseconds.csv", 206, "TIMESTAMP", "in seconds"),
    ("duplicated_row.csv", 10, "TIMESTAMP", "already on line 8"),
    ("no_agent.csv", 156, "OBJECT_TYPE", "no AGENT"),
    (
        "two_agents.csv",
        4,
        "OBJECT_TYPE",
        "the first, 00000000-0000-0000-0000-000000000001, is on line 3",
    ),
    (
        "agent_not_at_current.csv",
        3,
        "TIMESTAMP",
        "not observed at the last observed step",
    ),
    ("nan.csv", 13, "X", "not finite"),
    ("not_a_number.csv", 14, "Y", "not a number"),
    ("far.csv", 7, "X", ""),
    ("unknown_type.csv", 22, "OBJECT_TYPE", "PEDESTRIAN"),
    ("two_cities.csv", 32, "CITY_NAME", "differs"),
    ("type_changes.csv", 42, "OBJECT_TYPE", "on line"),
    ("missing_column.csv", 1, "CITY_NAME", "missing column"),
    ("short.csv", 202, "TIMESTAMP", "49 distinct time stamps"),
    ("empty.csv", 1, "header", "empty file"),
];

#[test]
fn every_defect_is_an_error_naming_file_line_and_column() {
    for (name, line, column, part) in DEFECTS {
        let path = fixture("bad").join(name);
        let err = read_sequence(&path).unwrap_err();
        match &err {
            DataError::Parse {
                path: p,
                row,
                column: c,
                message,
            } => {
                assert_eq!(p, &path, "{name}");
                assert_eq!((*row, c.as_str()), (line, column), "{name}: {err}");
                assert!(message.contains(part), "{name}: {err}");
            }
            other => panic!("{name}: not a parse error: {other}"),
        }
        // Loading a folder with the file fails with the same error.
        let err2 = Argoverse1::from_files(
            &[fixture("released/train/data/1.csv"), path.clone()],
            Split::Train,
            &SampleSpec::argoverse1(),
            &Argoverse1Options::default(),
        )
        .unwrap_err();
        assert_eq!(err2.to_string(), err.to_string());
    }
    let err = read_sequence(&fixture("bad/absent.csv")).unwrap_err();
    assert!(matches!(err, DataError::Io { .. }), "{err}");
}

#[test]
fn no_prefix_or_byte_flip_of_a_fixture_panics() {
    let bytes = std::fs::read(fixture("released/train/data/1.csv")).unwrap();
    let path = Path::new("1.csv");
    for cut in (0..bytes.len()).step_by(97) {
        let _ = parse_sequence(&bytes[..cut], path);
    }
    for i in (0..bytes.len()).step_by(131) {
        let mut b = bytes.clone();
        b[i] ^= 0x5a;
        let _ = parse_sequence(&b, path);
    }
}

/// The 3,900 public sequences (`Paulliant/argoverse-forecaster`, folder `data/`), when
/// `NEST_ARGOVERSE1` names their folder: every file's SHA-256 is the one in
/// `data/argoverse1/SHA256SUMS`, the split has 2,730 / 394 / 776 files, and every sequence
/// loads.
#[test]
fn the_real_sequences_match_the_manifest_and_load() {
    let Some(dir) = std::env::var_os("NEST_ARGOVERSE1").map(PathBuf::from) else {
        eprintln!("NEST_ARGOVERSE1 not set: the real Argoverse 1 sequences are not checked");
        return;
    };
    use sha2::Digest;
    let manifest = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/data/argoverse1/SHA256SUMS"
    ))
    .unwrap();
    let mut listed = 0;
    for line in manifest.lines() {
        let (hash, name) = line.split_once("  ").unwrap();
        let bytes = std::fs::read(dir.join(name)).unwrap();
        let got: String = sha2::Sha256::digest(&bytes)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        assert_eq!(got, hash, "{name}");
        listed += 1;
    }
    assert_eq!(listed, 3900);
    for (split, files) in [(Split::Train, 2730), (Split::Val, 394), (Split::Test, 776)] {
        let ds = load(&dir, split, split == Split::Train);
        assert_eq!(ds.stats().sequences, files, "{split}");
        assert_eq!(ds.stats().samples - ds.stats().extra_targets, files);
        for i in (0..ds.len()).step_by(97) {
            ds.get(i).unwrap();
        }
    }
}
