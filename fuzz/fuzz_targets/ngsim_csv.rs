//! Fuzzes the raw NGSIM trajectory-file reader (comma- or whitespace-separated): any bytes
//! must give a recording or a `DataError`, never a panic, and a recording that parses must
//! build samples without a panic.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use nest_data::ngsim::{CsvOptions, NgsimCsv, parse_csv};
use nest_data::{Dataset, SampleSpec, Split};

fuzz_target!(|data: &[u8]| {
    let Ok(rec) = parse_csv(Path::new("fuzz.csv"), data, Split::Test) else { return };
    let spec = SampleSpec { history: 3, future: 2, ..SampleSpec::ngsim() };
    let Ok(ds) = NgsimCsv::from_recordings(vec![rec], Split::Test, &spec, &CsvOptions::default()) else {
        return;
    };
    for i in 0..ds.len().min(8) {
        let _ = ds.get(i);
    }
});
