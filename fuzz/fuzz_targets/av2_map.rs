//! Fuzzes the Argoverse 2 map reader (`log_map_archive_<id>.json`): any bytes must give a map
//! or a `DataError`, never a panic; the lanes of a map that parses must go through sample
//! building (clipping to the range, resampling) without a panic too.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use nest_data::{SampleSpec, Scene, SceneIndex, SceneMeta, Split, Track, AgentClass};

fuzz_target!(|data: &[u8]| {
    let Ok(map) = nest_data::av2::parse_map(Path::new("log_map_archive_fuzz.json"), data) else {
        return;
    };
    // A target standing on the first centreline point of each of the first lanes.
    let spec = SampleSpec { history: 2, future: 1, range_m: 50.0, max_lanes: 8, lane_points: 5, ..SampleSpec::av2() };
    for lane in map.lanes.iter().take(4) {
        let Some(&[x, y]) = lane.centreline.first() else { continue };
        let track = Track::from_positions("0", AgentClass::Vehicle, vec![0, 1], vec![x - 1.0, x], vec![y, y]);
        let scene = Scene {
            meta: SceneMeta {
                dataset: "av2".into(),
                split: Split::Test,
                scene_id: "fuzz".into(),
                file: "fuzz".into(),
                frame_rate: 10.0,
            },
            tracks: vec![track],
            lanes: map.lanes.clone(),
        };
        let _ = SceneIndex::new(scene).build(0, &[0, 1, 2], &spec);
    }
});
