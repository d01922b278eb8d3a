//! Fuzzes the highD reader: the input is split at 0xFF bytes into the recordingMeta,
//! tracksMeta and tracks files; any bytes must give a recording or a `DataError`, never a
//! panic, and a recording that parses must build samples without a panic.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use nest_data::highd::parse_recording;
use nest_data::{SampleSpec, SceneIndex, Split};

fuzz_target!(|data: &[u8]| {
    let mut parts = data.splitn(3, |&b| b == 0xFF);
    let (Some(meta), Some(tracks_meta), Some(tracks)) = (parts.next(), parts.next(), parts.next()) else {
        return;
    };
    let files = [
        (Path::new("01_recordingMeta.csv"), meta),
        (Path::new("01_tracksMeta.csv"), tracks_meta),
        (Path::new("01_tracks.csv"), tracks),
    ];
    let Ok(recording) = parse_recording(files, Split::Test) else { return };
    let spec = SampleSpec { history: 3, future: 2, rate_hz: recording.meta.frame_rate, ..SampleSpec::highd() };
    for scene in recording.scenes {
        let index = SceneIndex::new(scene);
        let frames: Vec<i64> = index.frames().collect();
        for w in frames.windows(5).take(8) {
            for &(ti, _) in index.at(w[2]) {
                let _ = index.build(ti, w, &spec);
            }
        }
    }
});
