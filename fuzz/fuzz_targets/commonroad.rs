//! Fuzzes the CommonRoad scenario XML reader: any text must give a scenario or a `DataError`,
//! never a panic, and a scenario that parses must build samples without a panic.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use nest_data::commonroad::{CommonRoad, CommonRoadOptions, parse_scenario};
use nest_data::{Dataset, SampleSpec, Split};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(sc) = parse_scenario(Path::new("fuzz.xml"), text, Split::Test) else { return };
    let spec = SampleSpec { history: 3, future: 2, ..SampleSpec::ngsim() };
    let Ok(ds) = CommonRoad::from_scenarios(vec![sc], &spec, &CommonRoadOptions::default()) else {
        return;
    };
    for i in 0..ds.len().min(8) {
        let _ = ds.get(i);
    }
});
