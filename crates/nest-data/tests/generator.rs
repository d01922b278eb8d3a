//! Integration tests of the highD traffic generator: the IDM and MOBIL formulas against hand
//! computations and the homogeneous equilibrium, determinism, the format of the written files
//! (headers, ids, contiguous frames, meta consistency, the direction and lane conventions),
//! kinematic consistency, absence of collisions, and light versus dense traffic statistics.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Instant;

use approx::assert_abs_diff_eq;
use nest_data::DataError;
use nest_data::highd::format;
use nest_data::highd::generator::{
    GeneratorConfig, IdmParams, LaneChangeAccelerations, MobilParams, PositionNoise,
    RecordingSummary, Side, ballistic_update, generate, simulate, write_recording,
};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("nest-generator-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// One parsed CSV file: header and rows of fields.
struct Sheet {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Sheet {
    fn read(path: &Path) -> Self {
        let mut reader = csv::Reader::from_path(path).unwrap();
        let header = reader
            .headers()
            .unwrap()
            .iter()
            .map(str::to_owned)
            .collect();
        let rows = reader
            .records()
            .map(|r| r.unwrap().iter().map(str::to_owned).collect())
            .collect();
        Self { header, rows }
    }

    fn col(&self, name: &str) -> usize {
        self.header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name}"))
    }

    fn f(&self, row: usize, name: &str) -> f64 {
        self.rows[row][self.col(name)].parse().unwrap()
    }

    fn u(&self, row: usize, name: &str) -> u32 {
        self.rows[row][self.col(name)].parse().unwrap()
    }
}

/// The three files of one written recording.
struct Files {
    recording: Sheet,
    meta: Sheet,
    tracks: Sheet,
    summary: RecordingSummary,
    config: GeneratorConfig,
}

fn write(config: &GeneratorConfig, name: &str, seed: u64) -> Files {
    let dir = scratch(name);
    let start = Instant::now();
    let summary = write_recording(config, &dir, 1, seed).unwrap();
    println!(
        "{name}: {summary:?} in {:.2} s",
        start.elapsed().as_secs_f64()
    );
    let [r, m, t] = format::file_names(1);
    let files = Files {
        recording: Sheet::read(&dir.join(r)),
        meta: Sheet::read(&dir.join(m)),
        tracks: Sheet::read(&dir.join(t)),
        summary,
        config: config.clone(),
    };
    std::fs::remove_dir_all(&dir).unwrap();
    files
}

fn light() -> &'static Files {
    static FILES: OnceLock<Files> = OnceLock::new();
    FILES.get_or_init(|| {
        write(
            &GeneratorConfig {
                duration: 90.0,
                ..GeneratorConfig::light()
            },
            "light",
            7,
        )
    })
}

fn dense() -> &'static Files {
    static FILES: OnceLock<Files> = OnceLock::new();
    FILES.get_or_init(|| {
        write(
            &GeneratorConfig {
                duration: 90.0,
                ..GeneratorConfig::dense()
            },
            "dense",
            7,
        )
    })
}

fn both() -> [&'static Files; 2] {
    [light(), dense()]
}

// ---------------------------------------------------------------- IDM and MOBIL formulas

#[test]
fn idm_acceleration_matches_the_published_formula() {
    let idm = IdmParams {
        v0: 30.0,
        time_headway: 1.5,
        s0: 2.0,
        a_max: 1.0,
        b_comf: 1.5,
        delta: 4.0,
    };
    // s* = 2 + 20·1.5 + 20·2 / (2√1.5) = 48.329931618554525; a = 1 − (2/3)⁴ − (s*/30)².
    assert_abs_diff_eq!(
        idm.desired_gap(20.0, 2.0),
        48.329931618554525,
        epsilon = 1e-12
    );
    assert_abs_diff_eq!(
        idm.acceleration(20.0, 30.0, 2.0),
        -1.7928445200354828,
        epsilon = 1e-12
    );
    // Leader pulling away fast: vT + vΔv/(2√ab) < 0, so s* = s0 = 2 and a = 1 − (2/3)⁴ − (2/30)².
    assert_abs_diff_eq!(
        idm.acceleration(20.0, 30.0, -20.0),
        0.7980246913580247,
        epsilon = 1e-12
    );
    // Free road and at the desired speed.
    assert_abs_diff_eq!(
        idm.free_acceleration(20.0),
        1.0 - 16.0 / 81.0,
        epsilon = 1e-12
    );
    assert_abs_diff_eq!(idm.free_acceleration(30.0), 0.0, epsilon = 1e-12);
    // s_e(25) = (2 + 37.5) / √(1 − (25/30)⁴) = 54.89570113388321 and V_e inverts it.
    assert_abs_diff_eq!(
        idm.equilibrium_gap(25.0).unwrap(),
        54.89570113388321,
        epsilon = 1e-10
    );
    assert_abs_diff_eq!(
        idm.equilibrium_speed(54.89570113388321),
        25.0,
        epsilon = 1e-7
    );
    assert!(idm.equilibrium_gap(30.0).is_none());
    assert_eq!(idm.equilibrium_speed(1.5), 0.0);
    // At the equilibrium gap with Δv = 0 the acceleration vanishes.
    assert_abs_diff_eq!(
        idm.acceleration(25.0, 54.89570113388321, 0.0),
        0.0,
        epsilon = 1e-12
    );
}

#[test]
fn ballistic_update_is_exact_for_constant_acceleration_and_stops_at_zero() {
    let (s, v) = ballistic_update(10.0, 20.0, 1.5, 0.04);
    assert_abs_diff_eq!(s, 10.0 + 0.8 + 0.5 * 1.5 * 0.0016, epsilon = 1e-12);
    assert_abs_diff_eq!(v, 20.06, epsilon = 1e-12);
    // 0.1 m/s at −5 m/s² stops after 0.02 s and 0.001 m.
    let (s, v) = ballistic_update(0.0, 0.1, -5.0, 0.04);
    assert_abs_diff_eq!(s, 0.001, epsilon = 1e-12);
    assert_eq!(v, 0.0);
}

/// A platoon of identical IDM drivers behind a leader at constant speed `v` relaxes to the
/// homogeneous equilibrium gap `s_e(v) = (s0 + vT)/√(1 − (v/v0)^δ)`. At `Δv = 0` the IDM
/// acceleration vanishes exactly at `s_e`, independently of `dt`, so the discrete platoon's
/// fixed point is `s_e` itself; the residual is only the transient, which decays within the
/// ~10-30 s relaxation times of these parameters, far below 1e-4 relative after 900 s.
#[test]
fn a_platoon_of_identical_drivers_reaches_the_equilibrium_gap() {
    let idm = IdmParams::default();
    let (v, dt, n) = (25.0, 0.04, 10);
    let s_e = idm.equilibrium_gap(v).unwrap();
    let length = 5.0;
    // Leader at 1000 m; followers start 60 m apart (gap 55 m), at 18 m/s.
    let mut s: Vec<f64> = (0..=n).map(|k| 1000.0 - 60.0 * k as f64).collect();
    let mut vel = vec![18.0; n + 1];
    vel[0] = v;
    for _ in 0..(900.0 / dt) as usize {
        let acc: Vec<f64> = (0..=n)
            .map(|k| {
                if k == 0 {
                    0.0
                } else {
                    idm.acceleration(vel[k], s[k - 1] - length - s[k], vel[k] - vel[k - 1])
                }
            })
            .collect();
        for k in 0..=n {
            (s[k], vel[k]) = ballistic_update(s[k], vel[k], acc[k], dt);
        }
    }
    for k in 1..=n {
        let gap = s[k - 1] - length - s[k];
        assert!(
            (gap - s_e).abs() < 1e-4 * s_e,
            "vehicle {k}: gap {gap} vs s_e {s_e}"
        );
        assert!((vel[k] - v).abs() < 1e-4, "vehicle {k}: speed {}", vel[k]);
    }
}

#[test]
fn mobil_incentive_bias_and_safety_follow_the_criterion() {
    let mobil = MobilParams {
        politeness: 0.3,
        threshold: 0.1,
        bias_right: 0.3,
        b_safe: 4.0,
    };
    let acc = LaneChangeAccelerations {
        driver: -0.2,
        driver_after: 0.5,
        new_follower: 0.1,
        new_follower_after: -0.4,
        old_follower: 0.0,
        old_follower_after: 0.2,
    };
    // 0.7 + 0.3 (−0.5 + 0.2) = 0.61.
    assert_abs_diff_eq!(mobil.incentive(&acc), 0.61, epsilon = 1e-12);
    assert_abs_diff_eq!(mobil.advantage(&acc, Side::Right), 0.81, epsilon = 1e-12);
    assert_abs_diff_eq!(mobil.advantage(&acc, Side::Left), 0.21, epsilon = 1e-12);
    assert!(mobil.accepts(&acc, Side::Left) && mobil.accepts(&acc, Side::Right));
    // A small gain to the left is beaten by the bias, not to the right.
    let small = LaneChangeAccelerations {
        driver_after: -0.05,
        new_follower_after: 0.1,
        ..acc
    };
    assert!(!mobil.accepts(&small, Side::Left) && mobil.accepts(&small, Side::Right));
    // The new follower would brake harder than b_safe: unsafe whatever the gain.
    let unsafe_change = LaneChangeAccelerations {
        driver_after: 3.0,
        new_follower_after: -4.5,
        ..acc
    };
    assert!(!mobil.is_safe(&unsafe_change) && !mobil.accepts(&unsafe_change, Side::Right));
}

// ---------------------------------------------------------------- determinism

fn read_all(dir: &Path) -> Vec<Vec<u8>> {
    format::file_names(1)
        .iter()
        .map(|f| std::fs::read(dir.join(f)).unwrap())
        .collect()
}

#[test]
fn the_same_seed_gives_byte_identical_files_and_another_seed_other_files() {
    let config = GeneratorConfig {
        duration: 20.0,
        density: 20.0,
        ..GeneratorConfig::default()
    };
    let (a, b, c) = (scratch("det-a"), scratch("det-b"), scratch("det-c"));
    write_recording(&config, &a, 1, 42).unwrap();
    write_recording(&config, &b, 1, 42).unwrap();
    write_recording(&config, &c, 1, 43).unwrap();
    let (fa, fb, fc) = (read_all(&a), read_all(&b), read_all(&c));
    assert_eq!(fa, fb);
    assert_ne!(fa[2], fc[2]);
    assert_ne!(fa[1], fc[1]);
    for dir in [a, b, c] {
        std::fs::remove_dir_all(dir).unwrap();
    }
}

#[test]
fn generate_writes_numbered_recordings_from_distinct_streams() {
    let config = GeneratorConfig {
        duration: 10.0,
        lanes: 2,
        ..GeneratorConfig::light()
    };
    let dir = scratch("generate");
    let summaries = generate(&config, &dir.join("out"), 3, 5).unwrap();
    assert_eq!(
        summaries.iter().map(|s| s.id).collect::<Vec<_>>(),
        [1, 2, 3]
    );
    let tracks: Vec<Vec<u8>> = (1..=3)
        .map(|id| {
            for name in format::file_names(id) {
                assert!(dir.join("out").join(&name).is_file(), "{name}");
            }
            std::fs::read(dir.join("out").join(&format::file_names(id)[2])).unwrap()
        })
        .collect();
    assert!(tracks[0] != tracks[1] && tracks[1] != tracks[2]);
    // Recording 2 of `generate` is the one `write_recording` gives for id 2.
    let single = scratch("generate-single");
    write_recording(&config, &single, 2, 5).unwrap();
    assert_eq!(
        std::fs::read(single.join(&format::file_names(2)[2])).unwrap(),
        tracks[1]
    );
    // The in-memory simulation agrees with the written summary.
    assert_eq!(simulate(&config, 2, 5).unwrap().summary, summaries[1]);
    std::fs::remove_dir_all(dir).unwrap();
    std::fs::remove_dir_all(single).unwrap();
}

// ---------------------------------------------------------------- format

#[test]
fn headers_equal_the_format_constants() {
    for files in both() {
        assert_eq!(files.recording.header, format::RECORDING_META);
        assert_eq!(files.meta.header, format::TRACKS_META);
        assert_eq!(files.tracks.header, format::TRACKS);
        assert_eq!(files.recording.rows.len(), 1);
        assert!(
            files
                .tracks
                .rows
                .iter()
                .all(|r| r.len() == format::TRACKS.len())
        );
    }
}

fn markings(text: &str) -> Vec<f64> {
    text.split(';').map(|m| m.parse().unwrap()).collect()
}

#[test]
fn recording_meta_is_consistent_with_the_tracks() {
    for files in both() {
        let (r, m, c) = (&files.recording, &files.meta, &files.config);
        assert_eq!(r.u(0, "id"), 1);
        assert_eq!(r.u(0, "frameRate"), 25);
        assert_eq!(r.f(0, "speedLimit"), -1.0);
        assert_abs_diff_eq!(r.f(0, "duration"), c.duration, epsilon = 1e-9);
        assert_eq!(r.u(0, "numVehicles") as usize, m.rows.len());
        assert_eq!(r.u(0, "numVehicles") as usize, files.summary.vehicles);
        let trucks = (0..m.rows.len())
            .filter(|&k| m.rows[k][m.col("class")] == "Truck")
            .count();
        let cars = (0..m.rows.len())
            .filter(|&k| m.rows[k][m.col("class")] == "Car")
            .count();
        assert_eq!(cars + trucks, m.rows.len());
        assert_eq!(
            (r.u(0, "numCars") as usize, r.u(0, "numTrucks") as usize),
            (cars, trucks)
        );
        let frames: f64 = (0..m.rows.len()).map(|k| m.f(k, "numFrames")).sum();
        assert_abs_diff_eq!(r.f(0, "totalDrivenTime"), frames / 25.0, epsilon = 0.01);
        let distance: f64 = (0..m.rows.len()).map(|k| m.f(k, "traveledDistance")).sum();
        assert!((r.f(0, "totalDrivenDistance") - distance).abs() < 0.01 * m.rows.len() as f64);
        let (upper, lower) = (
            markings(&r.rows[0][r.col("upperLaneMarkings")]),
            markings(&r.rows[0][r.col("lowerLaneMarkings")]),
        );
        assert_eq!((upper.len(), lower.len()), (c.lanes + 1, c.lanes + 1));
        let all: Vec<f64> = upper.iter().chain(&lower).copied().collect();
        assert!(
            all.windows(2).all(|w| w[0] < w[1]),
            "markings top to bottom: {all:?}"
        );
    }
}

/// The rows of `tracks.csv` per track id, checking they come sorted by id then frame.
fn rows_by_id(tracks: &Sheet) -> BTreeMap<u32, Vec<usize>> {
    let mut by_id: BTreeMap<u32, Vec<usize>> = BTreeMap::new();
    let mut last = (0, 0);
    for k in 0..tracks.rows.len() {
        let key = (tracks.u(k, "id"), tracks.u(k, "frame"));
        assert!(
            key > last,
            "rows not sorted by id, frame at row {k}: {key:?} after {last:?}"
        );
        last = key;
        by_id.entry(key.0).or_default().push(k);
    }
    by_id
}

#[test]
fn tracks_are_contiguous_and_match_their_meta() {
    for files in both() {
        let (m, t) = (&files.meta, &files.tracks);
        let by_id = rows_by_id(t);
        let ids: Vec<u32> = (0..m.rows.len()).map(|k| m.u(k, "id")).collect();
        assert_eq!(
            ids,
            (1..=m.rows.len() as u32).collect::<Vec<_>>(),
            "ids 1..=N, unique"
        );
        assert_eq!(by_id.keys().copied().collect::<Vec<_>>(), ids);
        let last_frame = files.config.frames();
        for (k, &id) in ids.iter().enumerate() {
            let rows = &by_id[&id];
            let frames: Vec<u32> = rows.iter().map(|&r| t.u(r, "frame")).collect();
            let (first, last) = (m.u(k, "initialFrame"), m.u(k, "finalFrame"));
            assert_eq!(
                frames,
                (first..=last).collect::<Vec<_>>(),
                "track {id} contiguous"
            );
            assert_eq!(m.u(k, "numFrames") as usize, rows.len());
            assert!(first >= 1 && last <= last_frame);
            let changes = rows
                .windows(2)
                .filter(|w| t.u(w[0], "laneId") != t.u(w[1], "laneId"))
                .count();
            assert_eq!(m.u(k, "numLaneChanges") as usize, changes, "track {id}");
            let speeds: Vec<f64> = rows.iter().map(|&r| t.f(r, "xVelocity").abs()).collect();
            let max = speeds.iter().copied().fold(0.0, f64::max);
            assert_abs_diff_eq!(m.f(k, "maxXVelocity"), max, epsilon = 0.006);
            let mean = speeds.iter().sum::<f64>() / speeds.len() as f64;
            assert_abs_diff_eq!(m.f(k, "meanXVelocity"), mean, epsilon = 0.011);
            let x0 = t.f(rows[0], "x");
            let x1 = t.f(*rows.last().unwrap(), "x");
            assert_abs_diff_eq!(m.f(k, "traveledDistance"), (x1 - x0).abs(), epsilon = 0.011);
            let dhw: Vec<f64> = rows
                .iter()
                .filter(|&&r| t.u(r, "precedingId") != 0)
                .map(|&r| t.f(r, "dhw"))
                .collect();
            let min_dhw = if dhw.is_empty() {
                -1.0
            } else {
                dhw.iter().copied().fold(f64::INFINITY, f64::min)
            };
            assert_abs_diff_eq!(m.f(k, "minDHW"), min_dhw, epsilon = 0.006);
            for &r in rows {
                assert_eq!(t.f(r, "width"), m.f(k, "width"));
                assert_eq!(t.f(r, "height"), m.f(k, "height"));
            }
            let (class, length) = (&m.rows[k][m.col("class")], m.f(k, "width"));
            match class.as_str() {
                "Car" => assert!((3.8..=5.2).contains(&length)),
                "Truck" => assert!((12.0..=18.0).contains(&length)),
                other => panic!("class {other}"),
            }
        }
    }
}

#[test]
fn directions_lanes_and_positions_follow_the_conventions() {
    for files in both() {
        let (r, m, t, c) = (&files.recording, &files.meta, &files.tracks, &files.config);
        let upper = markings(&r.rows[0][r.col("upperLaneMarkings")]);
        let lower = markings(&r.rows[0][r.col("lowerLaneMarkings")]);
        let u = upper.len() as u32;
        let l = lower.len() as u32;
        let direction: BTreeMap<u32, u32> = (0..m.rows.len())
            .map(|k| (m.u(k, "id"), m.u(k, "drivingDirection")))
            .collect();
        let mut seen_lanes = std::collections::BTreeSet::new();
        for k in 0..t.rows.len() {
            let dir = direction[&t.u(k, "id")];
            let (xv, lane) = (t.f(k, "xVelocity"), t.u(k, "laneId"));
            let (y, h) = (t.f(k, "y"), t.f(k, "height"));
            let (x, w) = (t.f(k, "x"), t.f(k, "width"));
            let (lanes, marks) = match dir {
                1 => (2..=u, &upper),
                2 => (u + 2..=u + l, &lower),
                other => panic!("drivingDirection {other}"),
            };
            assert_eq!(
                dir == 1,
                xv <= 0.0 && !(dir == 2 && xv == 0.0),
                "row {k}: dir {dir}, xv {xv}"
            );
            assert!(
                lanes.contains(&lane),
                "row {k}: laneId {lane} for direction {dir}"
            );
            assert!(
                y >= marks[0] - 0.01 && y + h <= marks[marks.len() - 1] + 0.01,
                "row {k}: y {y}"
            );
            // The laneId is the area between markings holding the box centre.
            let centre = y + h / 2.0;
            let area = marks.iter().filter(|&&mk| mk <= centre).count() as u32;
            let expected = if dir == 1 { 1 + area } else { u + 1 + area };
            if marks.iter().all(|mk| (mk - centre).abs() > 0.02) {
                assert_eq!(lane, expected, "row {k}: centre {centre}");
            }
            assert!(
                x >= -0.01 && x + w <= c.section_length + 0.01,
                "row {k}: box inside section"
            );
            let centre_x = x + w / 2.0;
            let (front, back) = if dir == 2 {
                (c.section_length - centre_x, centre_x)
            } else {
                (centre_x, c.section_length - centre_x)
            };
            assert_abs_diff_eq!(t.f(k, "frontSightDistance"), front, epsilon = 0.02);
            assert_abs_diff_eq!(t.f(k, "backSightDistance"), back, epsilon = 0.02);
            seen_lanes.insert(lane);
        }
        assert_eq!(
            seen_lanes.len(),
            2 * c.lanes,
            "every lane used: {seen_lanes:?}"
        );
    }
}

/// Positions follow the written velocities and accelerations: over one second (25 frames)
/// `Δx = Σ (vₖ dt + aₖ dt²/2)` up to rounding (x to 0.01 m, v to 0.005 m/s, a to 0.0005 m/s²:
/// 0.01 + 25·0.04·0.005 ≈ 0.016 m) and `Δy` the trapezoid integral of `yVelocity` (the lateral
/// profile's curvature adds < 0.005 m).
#[test]
fn positions_integrate_the_written_velocities() {
    for files in both() {
        let t = &files.tracks;
        let dt = 0.04;
        let mut checked = 0;
        for rows in rows_by_id(t).values() {
            for window in rows.windows(26).step_by(10) {
                let (first, last) = (window[0], window[25]);
                if window.iter().any(|&r| t.f(r, "xVelocity").abs() < 0.5) {
                    continue;
                }
                let dx: f64 = window[..25]
                    .iter()
                    .map(|&r| t.f(r, "xVelocity") * dt + 0.5 * t.f(r, "xAcceleration") * dt * dt)
                    .sum();
                let x_err = t.f(last, "x") - t.f(first, "x") - dx;
                assert!(x_err.abs() < 0.03, "x drifts by {x_err} m at row {first}");
                let dy: f64 = window
                    .windows(2)
                    .map(|p| 0.5 * (t.f(p[0], "yVelocity") + t.f(p[1], "yVelocity")) * dt)
                    .sum();
                let y_err = t.f(last, "y") - t.f(first, "y") - dy;
                assert!(y_err.abs() < 0.03, "y drifts by {y_err} m at row {first}");
                checked += 1;
            }
        }
        assert!(checked > 1000, "{checked} windows");
    }
}

#[test]
fn lane_changes_move_laterally() {
    for files in both() {
        let t = &files.tracks;
        let lateral = (0..t.rows.len())
            .filter(|&k| t.f(k, "yVelocity").abs() > 0.1)
            .count();
        assert!(lateral > 0 && files.summary.lane_changes > 0);
        let max_vy = (0..t.rows.len())
            .map(|k| t.f(k, "yVelocity").abs())
            .fold(0.0, f64::max);
        assert!(
            max_vy < 2.5,
            "lateral speed {max_vy} m/s beyond a lane change's"
        );
    }
}

// ---------------------------------------------------------------- safety

/// For every frame and lane the boxes of consecutive vehicles along the driving direction do
/// not overlap, preceding/following are exactly those consecutive vehicles, `dhw` is the gap
/// between their boxes, `thw = dhw/|xVelocity|` and `ttc = dhw/(|v| − |v_p|)` where defined.
#[test]
fn no_collisions_and_consistent_headways() {
    for files in both() {
        let (m, t) = (&files.meta, &files.tracks);
        let direction: BTreeMap<u32, u32> = (0..m.rows.len())
            .map(|k| (m.u(k, "id"), m.u(k, "drivingDirection")))
            .collect();
        let mut groups: BTreeMap<(u32, u32), Vec<usize>> = BTreeMap::new();
        for k in 0..t.rows.len() {
            groups
                .entry((t.u(k, "frame"), t.u(k, "laneId")))
                .or_default()
                .push(k);
        }
        let mut min_gap = f64::INFINITY;
        for rows in groups.values_mut() {
            let dir = direction[&t.u(rows[0], "id")];
            // Order from the back of the lane to its front in the driving direction.
            rows.sort_by(|&a, &b| {
                let (xa, xb) = (t.f(a, "x"), t.f(b, "x"));
                if dir == 2 {
                    xa.total_cmp(&xb)
                } else {
                    xb.total_cmp(&xa)
                }
            });
            for pair in rows.windows(2) {
                let (back, front) = (pair[0], pair[1]);
                let gap = if dir == 2 {
                    t.f(front, "x") - (t.f(back, "x") + t.f(back, "width"))
                } else {
                    t.f(back, "x") - (t.f(front, "x") + t.f(front, "width"))
                };
                min_gap = min_gap.min(gap);
                assert!(
                    gap > 0.0,
                    "overlap of {} and {} at row {back}: {gap}",
                    t.u(back, "id"),
                    t.u(front, "id")
                );
                assert_eq!(t.u(back, "precedingId"), t.u(front, "id"));
                assert_eq!(t.u(front, "followingId"), t.u(back, "id"));
                let dhw = t.f(back, "dhw");
                assert_abs_diff_eq!(dhw, gap, epsilon = 0.03);
                assert_abs_diff_eq!(
                    t.f(back, "precedingXVelocity"),
                    t.f(front, "xVelocity"),
                    epsilon = 1e-9
                );
                let (v, vp) = (t.f(back, "xVelocity").abs(), t.f(front, "xVelocity").abs());
                if v > 0.5 {
                    let thw = t.f(back, "thw");
                    let tol = 0.0006 + (0.005 + 0.005 * thw) / v;
                    assert!((thw - dhw / v).abs() < tol, "thw {thw} vs {dhw}/{v}");
                }
                let ttc = t.f(back, "ttc");
                if v - vp > 0.02 {
                    // Interval of the exact value given the rounding of dhw (0.005 m), of
                    // each speed (0.005 m/s) and of ttc itself (0.0005 s).
                    let lo = (dhw - 0.005) / (v - vp + 0.01) - 0.0006;
                    let hi = (dhw + 0.005) / (v - vp - 0.01) + 0.0006;
                    assert!((lo..=hi).contains(&ttc), "ttc {ttc} vs {dhw}/({v} - {vp})");
                } else if v < vp - 0.02 {
                    assert_eq!(ttc, 0.0);
                }
            }
            let (first, last) = (rows[0], rows[rows.len() - 1]);
            assert_eq!(t.u(first, "followingId"), 0);
            assert_eq!(t.u(last, "precedingId"), 0);
            assert_eq!(
                (t.f(last, "dhw"), t.f(last, "thw"), t.f(last, "ttc")),
                (0.0, 0.0, 0.0)
            );
        }
        println!("smallest gap {min_gap:.2} m");
        assert!(min_gap > 0.3, "smallest bumper gap {min_gap} m");
    }
}

/// Neighbours on the adjacent lanes refer to vehicles recorded in the same frame, in the
/// driving direction's left/right lane, and on the right side of the vehicle along x.
#[test]
fn side_neighbours_are_on_the_adjacent_lanes() {
    for files in both() {
        let (m, t) = (&files.meta, &files.tracks);
        let u = files.config.lanes as u32 + 1;
        let direction: BTreeMap<u32, u32> = (0..m.rows.len())
            .map(|k| (m.u(k, "id"), m.u(k, "drivingDirection")))
            .collect();
        let mut at: BTreeMap<(u32, u32), usize> = BTreeMap::new();
        for k in 0..t.rows.len() {
            at.insert((t.u(k, "frame"), t.u(k, "id")), k);
        }
        let mut found = 0;
        for k in 0..t.rows.len() {
            let (frame, lane) = (t.u(k, "frame"), t.u(k, "laneId"));
            let dir = direction[&t.u(k, "id")];
            // Left is towards the median: +1 laneId for direction 1, −1 for direction 2.
            let (left, right) = if dir == 1 {
                (lane + 1, lane - 1)
            } else {
                (lane - 1, lane + 1)
            };
            let sign = if dir == 2 { 1.0 } else { -1.0 };
            let front = if dir == 2 {
                t.f(k, "x") + t.f(k, "width")
            } else {
                t.f(k, "x")
            };
            let rear = if dir == 2 {
                t.f(k, "x")
            } else {
                t.f(k, "x") + t.f(k, "width")
            };
            for (side, lane_side) in [("left", left), ("right", right)] {
                for (kind, column) in [("Preceding", 0), ("Alongside", 1), ("Following", 2)] {
                    let id = t.u(k, &format!("{side}{kind}Id"));
                    if id == 0 {
                        continue;
                    }
                    found += 1;
                    let j = at[&(frame, id)];
                    assert_eq!(t.u(j, "laneId"), lane_side, "row {k}: {side}{kind}");
                    assert!(lane_side >= 2 && lane_side != u + 1);
                    let o_front = if dir == 2 {
                        t.f(j, "x") + t.f(j, "width")
                    } else {
                        t.f(j, "x")
                    };
                    let o_rear = if dir == 2 {
                        t.f(j, "x")
                    } else {
                        t.f(j, "x") + t.f(j, "width")
                    };
                    match column {
                        0 => assert!(sign * (o_rear - front) > -0.02, "row {k}: {side}Preceding"),
                        1 => assert!(
                            sign * (o_front - rear) > -0.02 && sign * (front - o_rear) > -0.02
                        ),
                        _ => assert!(sign * (rear - o_front) > -0.02, "row {k}: {side}Following"),
                    }
                }
            }
        }
        assert!(found > 1000, "{found} side neighbours");
    }
}

// ---------------------------------------------------------------- traffic statistics

#[test]
fn light_traffic_is_fast_and_dense_traffic_slow_with_short_headways() {
    let (l, d) = (&light().summary, &dense().summary);
    println!("light: {l:?}\ndense: {d:?}");
    assert!(
        (20.0..=40.0).contains(&l.mean_speed),
        "light mean speed {}",
        l.mean_speed
    );
    assert!(
        d.mean_speed < l.mean_speed - 5.0,
        "dense {} vs light {}",
        d.mean_speed,
        l.mean_speed
    );
    assert!(
        (1.0..=3.0).contains(&d.mean_time_headway),
        "dense mean THW {}",
        d.mean_time_headway
    );
    assert!(l.mean_time_headway > d.mean_time_headway);
    assert!(d.vehicles > l.vehicles && d.rows > l.rows);
    for s in [l, d] {
        assert_eq!(s.cars + s.trucks, s.vehicles);
        let share = s.trucks as f64 / s.vehicles as f64;
        assert!((0.05..=0.3).contains(&share), "truck share {share}");
        let per_vehicle = s.lane_changes as f64 / s.vehicles as f64;
        assert!(
            (0.02..=1.0).contains(&per_vehicle),
            "lane changes per vehicle {per_vehicle}"
        );
    }
    // Observed density in the dense recording: vehicles per km and lane, near the target.
    let c = &dense().config;
    let density =
        d.rows as f64 / f64::from(d.frames) / (c.section_length / 1000.0) / (2.0 * c.lanes as f64);
    assert_abs_diff_eq!(d.mean_density, density, epsilon = 1e-9);
    println!("dense observed density {density:.1} veh/km/lane");
    assert!(
        (0.6 * 35.0..=1.3 * 35.0).contains(&density),
        "observed density {density}"
    );
    assert!(l.mean_density < d.mean_density);
}

/// Thousands of vehicles in one recording, and the Poisson demand `2 lanes ρ V_e(ρ)` is served:
/// the vehicles recorded match the demand over the duration within 10 % (plus those on the
/// section at frame 1).
#[test]
fn thousands_of_vehicles_and_the_demand_is_served() {
    let config = GeneratorConfig {
        duration: 500.0,
        section_length: 150.0,
        ..GeneratorConfig::default()
    };
    let start = Instant::now();
    let recording = simulate(&config, 1, 11).unwrap();
    let s = &recording.summary;
    println!("{s:?} in {:.2} s", start.elapsed().as_secs_f64());
    let demand = 2.0 * config.lanes as f64 * config.inflow_per_lane() * config.duration;
    assert!(s.vehicles >= 1000, "{} vehicles", s.vehicles);
    assert!(
        (s.vehicles as f64 - demand).abs() < 0.1 * demand,
        "{} vehicles vs demand {demand}",
        s.vehicles
    );
    assert_eq!(
        s.rows,
        recording.tracks.iter().map(|t| t.rows.len()).sum::<usize>()
    );
    assert!(
        recording
            .tracks
            .iter()
            .enumerate()
            .all(|(k, t)| t.id as usize == k + 1)
    );
}

// ---------------------------------------------------------------- configuration

fn field_of(config: GeneratorConfig) -> &'static str {
    match config.validate() {
        Err(DataError::InvalidConfig {
            what: "generator",
            field,
            ..
        }) => field,
        other => panic!("expected an invalid generator config, got {other:?}"),
    }
}

#[test]
fn validation_names_the_offending_field() {
    let d = GeneratorConfig::default;
    assert!(d().validate().is_ok() && GeneratorConfig::light().validate().is_ok());
    assert!(GeneratorConfig::dense().validate().is_ok());
    assert_eq!(field_of(GeneratorConfig { lanes: 0, ..d() }), "lanes");
    assert_eq!(field_of(GeneratorConfig { lanes: 7, ..d() }), "lanes");
    assert_eq!(
        field_of(GeneratorConfig {
            section_length: f64::NAN,
            ..d()
        }),
        "section_length"
    );
    assert_eq!(
        field_of(GeneratorConfig {
            duration: 0.0,
            ..d()
        }),
        "duration"
    );
    assert_eq!(
        field_of(GeneratorConfig {
            density: 0.0,
            ..d()
        }),
        "density"
    );
    assert_eq!(
        field_of(GeneratorConfig {
            density: 150.0,
            ..d()
        }),
        "density"
    );
    // 100 vehicles/km of trucks: 10 m spacing, shorter than a truck, no moving equilibrium.
    assert_eq!(
        field_of(GeneratorConfig {
            density: 100.0,
            truck_share: 1.0,
            ..d()
        }),
        "density"
    );
    assert_eq!(
        field_of(GeneratorConfig {
            truck_share: 1.5,
            ..d()
        }),
        "truck_share"
    );
    assert_eq!(
        field_of(GeneratorConfig {
            lane_width: 2.0,
            ..d()
        }),
        "lane_width"
    );
    assert_eq!(
        field_of(GeneratorConfig {
            speed_limit: Some(1.0),
            ..d()
        }),
        "speed_limit"
    );
    assert_eq!(
        field_of(GeneratorConfig {
            month: "13.2017".into(),
            ..d()
        }),
        "month"
    );
    assert_eq!(
        field_of(GeneratorConfig {
            week_day: "Tuesday".into(),
            ..d()
        }),
        "week_day"
    );
    assert_eq!(
        field_of(GeneratorConfig {
            start_time: "24:00".into(),
            ..d()
        }),
        "start_time"
    );
    assert_eq!(field_of(GeneratorConfig { substeps: 0, ..d() }), "substeps");
    assert_eq!(
        field_of(GeneratorConfig {
            warmup: -1.0,
            ..d()
        }),
        "warmup"
    );
    let dir = scratch("invalid");
    let err = generate(&GeneratorConfig { lanes: 0, ..d() }, &dir, 1, 0).unwrap_err();
    assert!(err.to_string().contains("lanes"), "{err}");
    match generate(&d(), &dir, 0, 0) {
        Err(DataError::InvalidConfig {
            field: "recordings",
            ..
        }) => {}
        other => panic!("{other:?}"),
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn config_serde_fills_defaults_and_rejects_unknown_fields() {
    let config: GeneratorConfig = serde_json::from_str(r#"{"lanes": 2, "density": 30.0}"#).unwrap();
    assert_eq!(
        config,
        GeneratorConfig {
            lanes: 2,
            density: 30.0,
            ..GeneratorConfig::default()
        }
    );
    let text = serde_json::to_string(&GeneratorConfig::dense()).unwrap();
    assert_eq!(
        serde_json::from_str::<GeneratorConfig>(&text).unwrap(),
        GeneratorConfig::dense()
    );
    assert!(serde_json::from_str::<GeneratorConfig>(r#"{"lane": 2}"#).is_err());
    let d = GeneratorConfig::default();
    assert_eq!((d.lanes, d.section_length, d.lane_width), (3, 420.0, 3.75));
    assert!(GeneratorConfig::dense().density > GeneratorConfig::dense().critical_density());
    assert!(GeneratorConfig::light().density < GeneratorConfig::light().critical_density());
}

#[test]
fn a_speed_limit_is_written_and_bounds_the_speeds() {
    let limit = 80.0 / 3.6;
    let config = GeneratorConfig {
        duration: 30.0,
        speed_limit: Some(limit),
        lanes: 2,
        ..GeneratorConfig::light()
    };
    let files = write(&config, "limit", 3);
    assert_abs_diff_eq!(files.recording.f(0, "speedLimit"), 22.22, epsilon = 1e-9);
    let m = &files.meta;
    for k in 0..m.rows.len() {
        // Desired speeds are at most 1.15 × the limit; IDM never accelerates past v0.
        assert!(m.f(k, "maxXVelocity") <= 1.15 * limit + 0.01);
    }
    assert!(files.summary.mean_speed < limit * 1.1 && files.summary.mean_speed > 15.0);
}

/// The position errors `noisy − clean` of every row of two simulations of the same recording,
/// per track, after checking that the traffic (ids, frames, velocities) is the same.
fn position_errors(noise: Option<PositionNoise>, seed: u64) -> Vec<Vec<[f64; 2]>> {
    let base = GeneratorConfig {
        duration: 40.0,
        density: 20.0,
        ..GeneratorConfig::default()
    };
    let clean = simulate(&base, 1, seed).unwrap();
    let noisy = simulate(
        &GeneratorConfig {
            position_noise: noise,
            ..base
        },
        1,
        seed,
    )
    .unwrap();
    assert_eq!(clean.tracks.len(), noisy.tracks.len());
    clean
        .tracks
        .iter()
        .zip(&noisy.tracks)
        .map(|(c, n)| {
            assert_eq!((c.id, c.rows.len()), (n.id, n.rows.len()));
            c.rows
                .iter()
                .zip(&n.rows)
                .map(|(a, b)| {
                    assert_eq!(a.frame, b.frame);
                    assert_eq!(a.x_velocity, b.x_velocity);
                    assert_eq!(a.x_acceleration, b.x_acceleration);
                    [b.x - a.x, b.y - a.y]
                })
                .collect()
        })
        .collect()
}

/// Standard deviation and lag-1 autocorrelation (within tracks) of one coordinate's errors.
fn error_stats(errors: &[Vec<[f64; 2]>], c: usize) -> (f64, f64, f64) {
    let all: Vec<f64> = errors.iter().flatten().map(|e| e[c]).collect();
    let n = all.len() as f64;
    let mean = all.iter().sum::<f64>() / n;
    let var = all.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n;
    let (mut num, mut pairs) = (0.0, 0.0);
    for track in errors {
        for w in track.windows(2) {
            num += (w[0][c] - mean) * (w[1][c] - mean);
            pairs += 1.0;
        }
    }
    (mean, var.sqrt(), num / pairs / var)
}

#[test]
fn position_noise_is_gauss_markov_with_the_configured_sigma_and_correlation() {
    let (sigma, tau) = (0.05, 0.5);
    let errors = position_errors(
        Some(PositionNoise {
            sigma_m: sigma,
            correlation_s: tau,
        }),
        3,
    );
    let rho = (-1.0f64 / (25.0 * tau)).exp(); // 0.923 at the 25 Hz frames
    for c in 0..2 {
        let (mean, sd, r1) = error_stats(&errors, c);
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((sd / sigma - 1.0).abs() < 0.1, "sd {sd}");
        assert!(
            (r1 - rho).abs() < 0.02,
            "lag-1 correlation {r1} against {rho}"
        );
    }
    // White noise: no correlation between frames.
    let white = position_errors(
        Some(PositionNoise {
            sigma_m: 0.1,
            correlation_s: 0.0,
        }),
        3,
    );
    let (_, sd, r1) = error_stats(&white, 0);
    assert!((sd / 0.1 - 1.0).abs() < 0.05, "sd {sd}");
    assert!(r1.abs() < 0.03, "lag-1 correlation {r1}");
}

#[test]
fn zero_noise_changes_nothing_and_the_noise_is_seeded() {
    let zero = position_errors(
        Some(PositionNoise {
            sigma_m: 0.0,
            correlation_s: 0.3,
        }),
        5,
    );
    assert!(zero.iter().flatten().all(|e| e == &[0.0, 0.0]));
    let noise = Some(PositionNoise {
        sigma_m: 0.05,
        correlation_s: 0.3,
    });
    let (a, b) = (position_errors(noise, 5), position_errors(noise, 5));
    assert_eq!(a, b);
    assert_ne!(a, position_errors(noise, 6));
}

#[test]
fn bad_position_noise_is_refused_by_name() {
    for (sigma_m, correlation_s, field) in [
        (-0.1, 0.0, "position_noise.sigma_m"),
        (f64::NAN, 0.0, "position_noise.sigma_m"),
        (0.05, -1.0, "position_noise.correlation_s"),
    ] {
        let config = GeneratorConfig {
            position_noise: Some(PositionNoise {
                sigma_m,
                correlation_s,
            }),
            ..GeneratorConfig::default()
        };
        assert_eq!(field_of(config), field);
    }
}
