//! Damaged copies of the bundled ETH/UCY files (written to a temporary folder; the bundled data
//! is untouched): a missing row is a masked step, not a broken fold; absurd coordinates and ids
//! are rejected with file, line and column; sample errors name the file and the sample.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use nest_data::eth_ucy::{EthUcy, bundled_root, parse_str};
use nest_data::track::MAX_COORDINATE_M;
use nest_data::{DataError, Dataset, SampleSpec, SceneIndex, Split};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("nest-damaged-{name}-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A copy of a bundled file with its lines edited.
fn damaged_copy(dir: &Path, name: &str, edit: impl Fn(&mut Vec<String>)) -> PathBuf {
    let text = std::fs::read_to_string(bundled_root().join(name)).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    edit(&mut lines);
    let path = dir.join(name);
    std::fs::write(&path, lines.join("\n") + "\n").unwrap();
    path
}

/// Builds every sample of the files, as `data inspect` and `eval` do.
fn build_every_sample(paths: &[PathBuf]) -> (EthUcy, Vec<nest_data::Sample>) {
    let ds = EthUcy::from_files(paths, Split::Test, &SampleSpec::eth_ucy()).unwrap();
    let samples = (0..ds.len())
        .map(|i| ds.get(i).unwrap_or_else(|e| panic!("sample {i}: {e}")))
        .collect();
    (ds, samples)
}

#[test]
fn a_deleted_row_makes_its_pedestrian_a_masked_neighbour_not_a_broken_fold() {
    let dir = temp_dir("deleted-row");
    let intact = build_every_sample(&[bundled_root().join("crowds_zara01.txt")]).0;
    assert_eq!(intact.stats().targets_with_gaps, 0);
    // Line 101 is pedestrian 4 at frame 110, inside its track.
    let path = damaged_copy(&dir, "crowds_zara01.txt", |lines| {
        assert!(lines[100].starts_with("110.0\t4.0\t"));
        lines.remove(100);
    });
    let (ds, samples) = build_every_sample(std::slice::from_ref(&path));
    let stats = ds.stats();
    assert!(stats.targets_with_gaps > 0, "{stats:?}");
    assert!(stats.samples < intact.stats().samples);
    assert_eq!(stats.rows + 1, intact.stats().rows);
    // Pedestrian 4 is never the target of a window over frame 110, but is a neighbour there
    // with the step masked.
    assert!(
        !samples
            .iter()
            .any(|s| s.target().id == "4" && s.frames.contains(&110))
    );
    let masked = samples.iter().any(|s| {
        let k = s.frames[..8].iter().position(|&f| f == 110);
        s.agents[1..]
            .iter()
            .any(|a| a.id == "4" && k.is_some_and(|k| !a.mask[k]))
    });
    assert!(
        masked,
        "pedestrian 4 appears with its frame-110 step masked"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn frames_shifted_in_half_the_file_still_build_every_sample() {
    let dir = temp_dir("shifted");
    let path = damaged_copy(&dir, "crowds_zara01.txt", |lines| {
        let half = lines.len() / 2;
        for line in &mut lines[half..] {
            let mut fields: Vec<String> = line.split('\t').map(str::to_string).collect();
            let frame: f64 = fields[0].parse().unwrap();
            fields[0] = format!("{:.1}", frame + 5.0);
            *line = fields.join("\t");
        }
    });
    let (ds, samples) = build_every_sample(&[path]);
    assert!(!samples.is_empty());
    assert!(ds.stats().targets_with_gaps > 0);
    std::fs::remove_dir_all(&dir).ok();
}

fn parse_error(text: &str) -> (usize, String, String) {
    match parse_str(text, Path::new("bad.txt"), "bad.txt", Split::Test) {
        Err(DataError::Parse {
            path,
            row,
            column,
            message,
        }) => {
            assert_eq!(path, Path::new("bad.txt"));
            (row, column, message)
        }
        other => panic!("expected a parse error, got {other:?}"),
    }
}

#[test]
fn coordinates_beyond_the_physical_bound_are_rejected_with_line_and_column() {
    let (row, column, message) = parse_error("0\t1\t1.0\t2.0\n10\t1\t1e30\t2.0\n");
    assert_eq!((row, column.as_str()), (2, "x"), "{message}");
    assert!(message.contains("bound"), "{message}");
    let (row, column, _) = parse_error(&format!("0\t1\t1.0\t{}\n", MAX_COORDINATE_M * 2.0));
    assert_eq!((row, column.as_str()), (1, "y"));
    let (_, column, message) = parse_error("0\t1\t1.0\tinf\n");
    assert_eq!(column, "y");
    assert!(message.contains("not finite"), "{message}");
    // At the bound itself the file is accepted.
    parse_str(
        &format!("0\t1\t{MAX_COORDINATE_M}\t0\n"),
        Path::new("ok.txt"),
        "ok.txt",
        Split::Test,
    )
    .unwrap();
}

#[test]
fn a_huge_frame_id_is_quoted_as_written() {
    let (row, column, message) = parse_error("0\t1\t1.0\t2.0\n1e18\t1\t1.0\t2.0\n");
    assert_eq!((row, column.as_str()), (2, "frame"));
    assert!(message.contains("\"1e18\""), "{message}");
    assert!(!message.contains("1000000000000000000"), "{message}");
}

#[test]
fn a_sample_that_does_not_fit_its_scene_names_the_file_and_the_sample() {
    let scene = parse_str(
        "0\t1\t1.0\t2.0\n10\t1\t1.5\t2.0\n10\t2\t3.0\t2.0\n",
        Path::new("scene.txt"),
        "scene.txt",
        Split::Test,
    )
    .unwrap();
    let index = SceneIndex::new(scene);
    let spec = SampleSpec {
        history: 2,
        future: 1,
        ..SampleSpec::eth_ucy()
    };
    // Track 1 (pedestrian 2) is not annotated at the current frame 0.
    match index.build(1, &[-10, 0, 10], &spec) {
        Err(e @ DataError::Sample { .. }) => {
            let text = e.to_string();
            assert!(
                text.starts_with("scene.txt: sample scene.txt/0/2:"),
                "{text}"
            );
        }
        other => panic!("expected a sample error, got {other:?}"),
    }
}
