//! Fuzzes the ETH/UCY reader: any bytes must give a scene or a `DataError`, never a panic;
//! a scene that parses must build its Social-GAN windows without a panic too.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use nest_data::{SampleSpec, SceneIndex, Split};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(scene) = nest_data::eth_ucy::parse_str(text, Path::new("fuzz.txt"), "fuzz.txt", Split::Test) else {
        return;
    };
    let spec = SampleSpec { history: 3, future: 2, ..SampleSpec::eth_ucy() };
    let index = SceneIndex::new(scene);
    let frames: Vec<i64> = index.frames().collect();
    for w in frames.windows(5).take(16) {
        for &(ti, _) in index.at(w[0]) {
            let _ = index.build(ti, w, &spec);
        }
    }
});
