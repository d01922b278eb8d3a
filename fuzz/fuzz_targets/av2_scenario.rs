//! Fuzzes the Argoverse 2 scenario reader (`scenario_<id>.parquet`, through the parquet
//! crate): any bytes must give a scenario or a `DataError`, never a panic; a scenario that
//! parses must build its focal track's sample without a panic too. `parse_scenario` contains
//! panics of the parquet decoder (returned as errors), so the default panic hook is restored
//! here in place of libfuzzer-sys's aborting one; a panic that escapes still aborts the run
//! (libfuzzer-sys catches it around the target).
#![no_main]

use std::path::Path;
use std::sync::Once;

use libfuzzer_sys::fuzz_target;
use nest_data::{SampleSpec, Scene, SceneIndex, SceneMeta, Split};

static HOOK: Once = Once::new();

fuzz_target!(|data: &[u8]| {
    HOOK.call_once(|| drop(std::panic::take_hook()));
    let Ok(s) = nest_data::av2::parse_scenario(Path::new("scenario_fuzz.parquet"), data.to_vec()) else {
        return;
    };
    let (Some(focal), Some(current)) = (s.focal_track_id.as_deref(), s.last_observed) else { return };
    let Some(ti) = s.tracks.iter().position(|t| t.id == focal) else { return };
    let spec = SampleSpec { history: 3, future: 2, ..SampleSpec::av2() };
    let scene = Scene {
        meta: SceneMeta {
            dataset: "av2".into(),
            split: Split::Test,
            scene_id: s.id.clone(),
            file: "fuzz".into(),
            frame_rate: 10.0,
        },
        tracks: s.tracks,
        lanes: Vec::new(),
    };
    let frames: Vec<i64> = (current - 2..=current + 2).collect();
    let _ = SceneIndex::new(scene).build(ti, &frames, &spec);
});
