//! ETH/UCY: the bundled files load, the Social-GAN windows equal an independent transcription
//! of Social-GAN's loop (`scripts/sgan_windows.py`), samples are in the target frame, and bad
//! lines are reported with file, line and column.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use nest_data::eth_ucy::{EthUcy, Fold, bundled_root, fold_files, parse_str};
use nest_data::sample::shared_samples;
use nest_data::sample::{FEAT_COS, FEAT_SIN, FEAT_X, FEAT_Y};
use nest_data::{DataError, Dataset, SampleSpec, Split};

fn golden() -> serde_json::Value {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/golden/eth_ucy_windows.json"
    );
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn windows_match_the_social_gan_loop_on_every_bundled_file() {
    let golden = golden();
    let spec = SampleSpec::eth_ucy();
    let files = golden.as_object().unwrap();
    assert_eq!(files.len(), 22);
    for (name, expected) in files {
        let ds = EthUcy::from_files(&[bundled_root().join(name)], Split::Test, &spec).unwrap();
        let s = ds.stats();
        assert_eq!(
            s.windows as u64,
            expected["windows"].as_u64().unwrap(),
            "{name}: windows"
        );
        assert_eq!(
            s.samples as u64,
            expected["targets"].as_u64().unwrap(),
            "{name}: targets"
        );
        assert_eq!(
            s.rows as u64,
            expected["rows"].as_u64().unwrap(),
            "{name}: rows"
        );
        assert_eq!(
            s.agents as u64,
            expected["pedestrians"].as_u64().unwrap(),
            "{name}: pedestrians"
        );
        assert_eq!(ds.len(), s.samples);
    }
}

#[test]
fn folds_are_leave_one_scene_out_without_leaks() {
    for fold in Fold::ALL {
        let test = fold_files(fold, Split::Test);
        let train = fold_files(fold, Split::Train);
        let val = fold_files(fold, Split::Val);
        assert!(!test.is_empty() && !train.is_empty() && train.len() == val.len());
        let stem = |f: &String| {
            f.trim_end_matches(".txt")
                .trim_end_matches("_train")
                .trim_end_matches("_val")
                .to_string()
        };
        for f in train.iter().chain(&val) {
            assert!(
                !test.iter().any(|t| stem(t) == stem(f)),
                "{fold:?}: {f} leaks the test scene"
            );
        }
        for f in test.iter().chain(&train).chain(&val) {
            assert!(bundled_root().join(f).exists(), "{f} is bundled");
        }
    }
    assert_eq!(
        fold_files(Fold::Univ, Split::Test),
        vec!["students001.txt", "students003.txt"]
    );
}

#[test]
fn the_splits_of_a_fold_share_no_sample_and_the_check_sees_a_leak() {
    let spec = SampleSpec::eth_ucy();
    let load = |split| {
        let ds = EthUcy::load(&bundled_root(), Fold::Zara1, split, &spec).unwrap();
        (0..ds.len())
            .map(|i| ds.get(i).unwrap())
            .collect::<Vec<_>>()
    };
    let (train, val, test) = (load(Split::Train), load(Split::Val), load(Split::Test));
    assert!(shared_samples(&train, &val).is_empty());
    assert!(shared_samples(&train, &test).is_empty());
    assert!(shared_samples(&val, &test).is_empty());
    // A leak is seen: the val split appended to the training samples.
    let leaky: Vec<_> = train.iter().chain(&val[..3]).cloned().collect();
    let shared = shared_samples(&leaky, &val);
    let expected: Vec<&str> = val[..3].iter().map(|s| s.id.as_str()).collect();
    assert_eq!(shared, expected);
}

#[test]
fn samples_are_target_centric_and_round_trip_to_world() {
    let spec = SampleSpec::eth_ucy();
    let ds = EthUcy::load(&bundled_root(), Fold::Zara1, Split::Test, &spec).unwrap();
    assert!(ds.len() > 100);
    let scene = ds.scenes().next().unwrap().clone();
    for i in [0, ds.len() / 2, ds.len() - 1] {
        let s = ds.get(i).unwrap();
        let t = s.target();
        assert_eq!(t.features.len(), 8);
        assert!(
            t.mask.iter().all(|&m| m),
            "targets are observed at all 8 steps"
        );
        assert!(s.future_mask.iter().all(|&m| m) && s.future.len() == 12);
        let cur = t.features[7];
        assert!(
            cur[FEAT_X].abs() < 1e-5 && cur[FEAT_Y].abs() < 1e-5,
            "origin at the current position"
        );
        // The local x axis is along the heading: current heading is 0 in the local frame.
        assert!((cur[FEAT_SIN]).abs() < 1e-4 && (cur[FEAT_COS] - 1.0).abs() < 1e-4);
        assert!(
            s.agents.len() >= 2,
            "kept windows have at least two targets"
        );
        // World coordinates equal the raw file rows.
        let track = scene.tracks.iter().find(|tr| tr.id == t.id).unwrap();
        for (k, p) in s.future_world().iter().enumerate() {
            let r = track.index_of(s.frames[8 + k]).unwrap();
            let p = p.unwrap();
            assert!((p[0] - track.x[r]).abs() < 1e-4 && (p[1] - track.y[r]).abs() < 1e-4);
        }
        for (k, p) in s.history_world().iter().enumerate() {
            let r = track.index_of(s.frames[k]).unwrap();
            let p = p.unwrap();
            assert!((p[0] - track.x[r]).abs() < 1e-4 && (p[1] - track.y[r]).abs() < 1e-4);
        }
    }
}

#[test]
fn bad_lines_name_file_line_and_column() {
    let path = Path::new("bad.txt");
    let parse = |text: &str| parse_str(text, path, "bad.txt", Split::Test);
    let expect = |text: &str, row: usize, column: &str| match parse(text) {
        Err(DataError::Parse {
            path: p,
            row: r,
            column: c,
            ..
        }) => {
            assert_eq!(
                (p, r, c.as_str()),
                (PathBuf::from("bad.txt"), row, column),
                "{text:?}"
            );
        }
        other => panic!("{text:?}: expected a parse error, got {other:?}"),
    };
    expect("0\t1\t1.0\t2.0\n10\t1\tabc\t2.0\n", 2, "x");
    expect("0\t1\t1.0\n", 1, "line");
    expect("0\t1\t1.0\tNaN\n", 1, "y");
    expect("0\t1\t1.0\tinf\n", 1, "y");
    expect("0.5\t1\t1.0\t2.0\n", 1, "frame");
    expect("0\t1.5\t1.0\t2.0\n", 1, "ped");
    expect("10\t1\t1.0\t2.0\n0\t2\t1.0\t2.0\n", 2, "frame");
    expect("10\t1\t1.0\t2.0\n10\t1\t1.5\t2.0\n", 2, "frame");
    // Blank lines and space separators are accepted.
    let scene = parse("0 1 1.0 2.0\n\n10 1 1.5 2.0\n").unwrap();
    assert_eq!(scene.tracks[0].frames, vec![0, 10]);
}

#[test]
fn gaps_become_masks() {
    // Pedestrian 3 appears only in the middle of the window: a neighbour with masked steps.
    let mut text = String::new();
    for f in 0..20 {
        text += &format!("{}\t1\t{}\t0.0\n", f * 10, f as f64 * 0.5);
        text += &format!("{}\t2\t{}\t1.0\n", f * 10, f as f64 * 0.4);
        if (3..6).contains(&f) {
            text += &format!("{}\t3\t1.0\t{}\n", f * 10, f as f64);
        }
    }
    let dir = std::env::temp_dir().join(format!("nest-eth-gaps-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("toy.txt");
    std::fs::write(&file, text).unwrap();
    let ds = EthUcy::from_files(&[file], Split::Test, &SampleSpec::eth_ucy()).unwrap();
    assert_eq!(ds.len(), 2);
    let s = ds.get(0).unwrap();
    assert_eq!(s.agents.len(), 3);
    let gap = s.agents.iter().find(|a| a.id == "3").unwrap();
    assert_eq!(
        gap.mask,
        vec![false, false, false, true, true, true, false, false]
    );
    assert!(gap.features[0].iter().all(|&v| v == 0.0));
    // Finite-difference velocity of pedestrian 1: 0.5 m per 0.4 s = 1.25 m/s along its heading.
    let t = s.target();
    assert!(
        (t.features[7][2] - 1.25).abs() < 1e-5,
        "{:?}",
        t.features[7]
    );
    std::fs::remove_dir_all(&dir).ok();
}
