//! The highD adapter on small recordings written in the genuine highD column layout: the
//! coordinate mapping of both driving directions, lanes from the markings, resampling to 5 Hz,
//! splits by recording, and errors naming file, line and column.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use nest_data::highd::format::{RECORDING_META, TRACKS, TRACKS_META, file_names};
use nest_data::highd::{Highd, HighdOptions, read_recording, split_recordings};
use nest_data::sample::{FEAT_VX, FEAT_X, FEAT_Y};
use nest_data::{DataError, Dataset, SampleSpec, Split};

/// A vehicle of the fixture: id, direction, lane centre y (image), speed (m/s, signed along
/// image x), start x of the box's upper-left corner, class.
struct Vehicle {
    id: u32,
    direction: u8,
    lane: i64,
    centre_y: f64,
    vx: f64,
    x0: f64,
    class: &'static str,
}

const LENGTH: f64 = 4.5;
const WIDTH: f64 = 1.8;
const FRAMES: i64 = 300;

fn vehicles() -> Vec<Vehicle> {
    vec![
        Vehicle {
            id: 1,
            direction: 2,
            lane: 5,
            centre_y: 13.875,
            vx: 30.0,
            x0: 10.0,
            class: "Car",
        },
        Vehicle {
            id: 2,
            direction: 1,
            lane: 2,
            centre_y: 2.875,
            vx: -25.0,
            x0: 400.0,
            class: "Truck",
        },
        Vehicle {
            id: 3,
            direction: 2,
            lane: 6,
            centre_y: 17.625,
            vx: 30.0,
            x0: 0.0,
            class: "Car",
        },
    ]
}

fn write_recording(dir: &Path, id: u32, tracks_edit: impl Fn(&mut Vec<String>)) {
    std::fs::create_dir_all(dir).unwrap();
    let [meta, tracks_meta, tracks] = file_names(id);
    let vs = vehicles();
    let mut m = vec![RECORDING_META.join(",")];
    m.push(format!(
        "{id},25,1,-1,9,Tue,08:00,{},0,0,3,2,1,1.00;4.75;8.50,12.00;15.75;19.50",
        FRAMES as f64 / 25.0
    ));
    std::fs::write(dir.join(meta), m.join("\n") + "\n").unwrap();
    let mut tm = vec![TRACKS_META.join(",")];
    for v in &vs {
        tm.push(format!(
            "{},{LENGTH},{WIDTH},1,{FRAMES},{FRAMES},{},{},0,0,0,0,-1,-1,-1,0",
            v.id, v.class, v.direction
        ));
    }
    std::fs::write(dir.join(tracks_meta), tm.join("\n") + "\n").unwrap();
    let mut rows = vec![TRACKS.join(",")];
    for v in &vs {
        for f in 1..=FRAMES {
            let x = v.x0 + v.vx * (f - 1) as f64 / 25.0;
            let y = v.centre_y - WIDTH / 2.0;
            rows.push(format!(
                "{f},{},{x:.3},{y:.3},{LENGTH},{WIDTH},{},0,0,0,0,0,0,{},0,0,0,0,0,0,0,0,0,0,{}",
                v.id,
                v.vx,
                if v.id == 3 { 1.5 } else { 0.0 },
                v.lane
            ));
        }
    }
    tracks_edit(&mut rows);
    std::fs::write(dir.join(tracks), rows.join("\n") + "\n").unwrap();
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("nest-highd-{name}-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    dir
}

#[test]
fn both_directions_drive_towards_plus_x_with_lanes_from_markings() {
    let dir = temp_dir("directions");
    write_recording(&dir, 1, |_| {});
    let rec = read_recording(&dir, 1, Split::Train).unwrap();
    assert_eq!(rec.meta.upper_markings, vec![1.0, 4.75, 8.5]);
    let [d1, d2] = &rec.scenes;
    assert_eq!(d1.tracks.len(), 1);
    assert_eq!(d2.tracks.len(), 2);
    for t in d1.tracks.iter().chain(&d2.tracks) {
        assert!(
            t.vx.as_ref().unwrap().iter().all(|&v| v > 0.0),
            "vehicle {} drives +x",
            t.id
        );
        assert!(t.x.windows(2).all(|w| w[1] > w[0]));
    }
    // Box centres: direction 2 is (x + l/2, -(y + w/2)); direction 1 is (-(x + l/2), y + w/2).
    let car = &d2.tracks[0];
    assert!((car.x[0] - (10.0 + LENGTH / 2.0)).abs() < 1e-9 && (car.y[0] + 13.875).abs() < 1e-9);
    let truck = &d1.tracks[0];
    assert!(
        (truck.x[0] + (400.0 + LENGTH / 2.0)).abs() < 1e-9 && (truck.y[0] - 2.875).abs() < 1e-9
    );
    // Lanes: upper lanes 2, 3 in direction 1; lower lanes 5, 6 in direction 2.
    let ids = |s: &nest_data::Scene| s.lanes.iter().map(|l| l.id.clone()).collect::<Vec<_>>();
    assert_eq!(ids(d1), vec!["2", "3"]);
    assert_eq!(ids(d2), vec!["5", "6"]);
    for lane in d1.lanes.iter().chain(&d2.lanes) {
        assert!(
            lane.centreline.windows(2).all(|w| w[1][0] > w[0][0]),
            "driving order"
        );
        // Left boundary towards the median: larger mapped y than the right one.
        assert!(lane.left.as_ref().unwrap()[0][1] > lane.right.as_ref().unwrap()[0][1]);
    }
    assert!((d2.lanes[0].centreline[0][1] + 13.875).abs() < 1e-9);
    assert!((d1.lanes[0].centreline[0][1] - 2.875).abs() < 1e-9);
    assert_eq!(rec.traffic.rows, 3 * FRAMES as usize);
    assert!((rec.traffic.mean_speed - (30.0 + 25.0 + 30.0) / 3.0).abs() < 1e-9);
    assert!((rec.traffic.mean_time_headway - 1.5).abs() < 1e-9);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn samples_are_resampled_to_5_hz_in_the_vehicle_frame() {
    let dir = temp_dir("samples");
    write_recording(&dir, 1, |_| {});
    let spec = SampleSpec::highd();
    let opts = HighdOptions {
        recordings: Some(vec![1]),
        ..HighdOptions::default()
    };
    let ds = Highd::load(&dir, Split::Test, &spec, &opts).unwrap();
    // Per vehicle: current frames 76, 81, ..., 291 (one future step, frame c + 5 <= 300): 44.
    assert_eq!(ds.len(), 3 * 44);
    assert_eq!(ds.stats().vehicles_too_short, 0);
    let s = (0..ds.len())
        .map(|i| ds.get(i).unwrap())
        .find(|s| s.target().id == "1" && s.frame == 76)
        .unwrap();
    assert_eq!(s.frames[15], 76);
    assert_eq!(s.frames[0], 1);
    assert_eq!(s.frames[16], 81);
    let t = s.target();
    assert!(t.mask.iter().all(|&m| m));
    for (k, f) in t.features.iter().enumerate() {
        let expected = -30.0 * 0.2 * (15 - k) as f32;
        assert!(
            (f[FEAT_X] - expected).abs() < 1e-3 && f[FEAT_Y].abs() < 1e-3,
            "step {k}: {f:?}"
        );
        assert!((f[FEAT_VX] - 30.0).abs() < 1e-4);
    }
    for (k, p) in s.future.iter().enumerate() {
        let expected = 30.0 * 0.2 * (k + 1) as f32;
        assert_eq!(s.future_mask[k], 76 + 5 * (k as i64 + 1) <= FRAMES);
        if s.future_mask[k] {
            assert!((p[0] - expected).abs() < 1e-3 && p[1].abs() < 1e-3);
        }
    }
    // The neighbour is vehicle 3 (same direction); the truck drives the other way.
    assert_eq!(s.agents.len(), 2);
    assert_eq!(s.agents[1].id, "3");
    // Lanes in the target frame: own lane at y = 0, lane 6 (further from the median) at -3.75.
    let lane = |id: &str| s.lanes.iter().find(|l| l.id == id).unwrap();
    assert!(lane("5").points.iter().all(|p| p[1].abs() < 1e-3));
    assert!(lane("6").points.iter().all(|p| (p[1] + 3.75).abs() < 1e-3));
    // Stride 5 keeps every fifth current frame.
    let opts = HighdOptions {
        stride: 5,
        recordings: Some(vec![1]),
    };
    assert_eq!(
        Highd::load(&dir, Split::Test, &spec, &opts).unwrap().len(),
        3 * 9
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn splits_are_by_recording() {
    assert_eq!(split_recordings(&[4], Split::Train), vec![4]);
    assert!(split_recordings(&[4], Split::Test).is_empty());
    let ids: Vec<u32> = (1..=10).collect();
    assert_eq!(split_recordings(&ids, Split::Test), vec![9, 10]);
    assert_eq!(split_recordings(&ids, Split::Val), vec![8]);
    assert_eq!(
        split_recordings(&ids, Split::Train),
        (1..=7).collect::<Vec<_>>()
    );
    let dir = temp_dir("split");
    write_recording(&dir, 1, |_| {});
    write_recording(&dir, 2, |_| {});
    let spec = SampleSpec::highd();
    let test = Highd::load(&dir, Split::Test, &spec, &HighdOptions::default()).unwrap();
    assert_eq!(test.stats().recordings, vec![2]);
    let train = Highd::load(&dir, Split::Train, &spec, &HighdOptions::default()).unwrap();
    assert_eq!(train.stats().recordings, vec![1]);
    assert!(matches!(
        Highd::load(&dir, Split::Val, &spec, &HighdOptions::default()),
        Err(DataError::InvalidConfig { field: "split", .. })
    ));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_files_name_file_line_and_column() {
    type Edit = Box<dyn Fn(&mut Vec<String>)>;
    let cases: Vec<(&str, Edit, usize, &str)> = vec![
        (
            "number",
            Box::new(|r: &mut Vec<String>| r[5] = r[5].replace(",30,", ",fast,")),
            6,
            "xVelocity",
        ),
        (
            "nan",
            Box::new(|r: &mut Vec<String>| r[3] = r[3].replace(",30,", ",NaN,")),
            4,
            "xVelocity",
        ),
        (
            "backwards",
            Box::new(|r: &mut Vec<String>| r.swap(3, 4)),
            5,
            "frame",
        ),
        (
            "duplicate",
            Box::new(|r: &mut Vec<String>| {
                let dup = r[3].clone();
                r.insert(4, dup);
            }),
            5,
            "frame",
        ),
        (
            "unknown",
            Box::new(|r: &mut Vec<String>| r[2] = r[2].replacen("2,1,", "2,9,", 1)),
            3,
            "id",
        ),
        (
            "missing",
            Box::new(|r: &mut Vec<String>| r[0] = r[0].replace("laneId", "lane")),
            1,
            "laneId",
        ),
    ];
    for (name, edit, line, column) in cases {
        let dir = temp_dir(name);
        write_recording(&dir, 1, edit);
        match read_recording(&dir, 1, Split::Train) {
            Err(DataError::Parse {
                path,
                row,
                column: c,
                message,
            }) => {
                assert!(
                    path.ends_with("01_tracks.csv"),
                    "{name}: {}",
                    path.display()
                );
                assert_eq!((row, c.as_str()), (line, column), "{name}: {message}");
            }
            other => panic!("{name}: expected a parse error, got {other:?}"),
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}

/// Rewrites the recording's `tracksMeta` file with `edit` applied to its lines.
fn edit_tracks_meta(dir: &Path, id: u32, edit: impl Fn(&mut Vec<String>)) {
    let path = dir.join(&file_names(id)[1]);
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    edit(&mut lines);
    std::fs::write(&path, lines.join("\n") + "\n").unwrap();
}

#[test]
fn metadata_contradicting_the_tracks_names_file_vehicle_and_field() {
    // Line 2 of tracksMeta is vehicle 1 (direction 2, 300 frames from frame 1).
    type Edit = Box<dyn Fn(&mut Vec<String>)>;
    let field = |k: usize, value: &'static str| -> Edit {
        Box::new(move |l: &mut Vec<String>| {
            let mut f: Vec<&str> = l[1].split(',').collect();
            f[k] = value;
            l[1] = f.join(",");
        })
    };
    let cases: Vec<(&str, Edit)> = vec![
        ("drivingDirection", field(7, "1")),
        ("initialFrame", field(3, "2")),
        ("finalFrame", field(4, "299")),
        ("numFrames", field(5, "301")),
    ];
    for (column, edit) in cases {
        let dir = temp_dir(&format!("meta-{column}"));
        write_recording(&dir, 1, |_| {});
        edit_tracks_meta(&dir, 1, edit);
        match read_recording(&dir, 1, Split::Train) {
            Err(DataError::Parse {
                path,
                row,
                column: c,
                message,
            }) => {
                assert!(path.ends_with("01_tracksMeta.csv"), "{}", path.display());
                assert_eq!((row, c.as_str()), (2, column), "{message}");
                assert!(message.starts_with("vehicle 1:"), "{message}");
            }
            other => panic!("{column}: expected a parse error, got {other:?}"),
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}

#[test]
fn absurd_positions_and_integer_tokens_are_rejected_as_written() {
    type Edit = Box<dyn Fn(&mut Vec<String>)>;
    let cases: Vec<(&str, Edit, &str)> = vec![
        (
            "x",
            Box::new(|r: &mut Vec<String>| {
                let mut f: Vec<String> = r[3].split(',').map(str::to_string).collect();
                f[2] = "1e30".into();
                r[3] = f.join(",");
            }),
            "bound",
        ),
        (
            "frame",
            Box::new(|r: &mut Vec<String>| {
                let mut f: Vec<String> = r[3].split(',').map(str::to_string).collect();
                f[0] = "1e18".into();
                r[3] = f.join(",");
            }),
            "\"1e18\" is not an integer",
        ),
    ];
    for (column, edit, needle) in cases {
        let dir = temp_dir(&format!("absurd-{column}"));
        write_recording(&dir, 1, edit);
        match read_recording(&dir, 1, Split::Train) {
            Err(DataError::Parse {
                row,
                column: c,
                message,
                ..
            }) => {
                assert_eq!((row, c.as_str()), (4, column), "{message}");
                assert!(message.contains(needle), "{message}");
            }
            other => panic!("{column}: expected a parse error, got {other:?}"),
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}

/// Sets `xVelocity` (column 7) of track line `line` (1-based; line 2 is vehicle 1, direction 2
/// (towards +x), frame 1).
fn set_x_velocity(line: usize, vx: &'static str) -> impl Fn(&mut Vec<String>) {
    move |rows: &mut Vec<String>| {
        let mut f: Vec<String> = rows[line - 1].split(',').map(str::to_string).collect();
        f[6] = vx.to_string();
        rows[line - 1] = f.join(",");
    }
}

#[test]
fn creeping_backwards_under_the_tolerance_is_read_and_counted() {
    use nest_data::highd::reader::DIRECTION_TOLERANCE;
    assert_eq!(DIRECTION_TOLERANCE, 1.0);
    let dir = temp_dir("creep");
    // Vehicle 1 drives towards +x (direction 2); two of its rows creep backwards, one row of
    // vehicle 2 (direction 1, towards -x) creeps towards +x.
    write_recording(&dir, 1, |rows| {
        set_x_velocity(2, "-0.9")(rows);
        set_x_velocity(3, "-0.3")(rows);
        set_x_velocity(2 + FRAMES as usize, "0.9")(rows);
    });
    let rec = read_recording(&dir, 1, Split::Train).unwrap();
    assert_eq!(rec.backward_creep_rows, 3);
    // The row's velocity is kept as written (mapped: direction 2 keeps x's sign).
    let v1 = rec.scenes[1].tracks.iter().find(|t| t.id == "1").unwrap();
    assert_eq!(v1.vx.as_ref().unwrap()[0], -0.9);
    let data = Highd::load(
        &dir,
        Split::Test,
        &SampleSpec::highd(),
        &HighdOptions {
            stride: 1,
            recordings: Some(vec![1]),
        },
    )
    .unwrap();
    assert_eq!(data.stats().backward_creep_rows, 3);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn moving_backwards_at_the_tolerance_or_faster_is_a_contradiction() {
    for vx in ["-1.1", "-1"] {
        let dir = temp_dir(&format!("backwards{vx}"));
        write_recording(&dir, 1, set_x_velocity(5, vx));
        match read_recording(&dir, 1, Split::Train) {
            Err(DataError::Parse {
                path,
                row,
                column,
                message,
            }) => {
                assert!(path.ends_with("01_tracksMeta.csv"), "{}", path.display());
                assert_eq!((row, column.as_str()), (2, "drivingDirection"), "{message}");
                assert!(message.starts_with("vehicle 1:"), "{message}");
                assert!(message.contains(&format!("xVelocity {}", vx.parse::<f64>().unwrap())));
                assert!(message.ends_with("01_tracks.csv:5"), "{message}");
            }
            other => panic!("{vx}: expected a parse error, got {other:?}"),
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}

#[test]
fn split_all_reads_every_recording_as_test_data() {
    let dir = temp_dir("split-all");
    for id in 1..=3 {
        write_recording(&dir, id, |_| {});
    }
    let source = nest_data::registry::Source {
        dataset: "highd".into(),
        path: Some(dir.clone()),
        fold: None,
        split: nest_data::Selection::All,
        highd: HighdOptions::default(),
        av2: Default::default(),
        nuscenes: Default::default(),
        ngsim: Default::default(),
        argoverse1: Default::default(),
        commonroad: Default::default(),
    };
    let spec = SampleSpec::highd();
    let all = source.open(&spec).unwrap();
    let parts: usize = Split::ALL
        .iter()
        .map(|&s| Highd::load(&dir, s, &spec, &HighdOptions::default()).map_or(0, |d| d.len()))
        .sum();
    // Three recordings: train 1, val 2, test 3; all of them together.
    assert_eq!(all.len(), parts);
    assert_eq!(source.source_files().unwrap().len(), 9);
    let inspection = all.inspect("highd", nest_data::Selection::All).unwrap();
    assert_eq!((inspection.files, inspection.split.as_str()), (9, "all"));
    assert_eq!(inspection.counts["rows_backward_creep"], 0);
    std::fs::remove_dir_all(&dir).ok();
}
