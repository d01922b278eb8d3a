//! Fuzzes the MATLAB level-5 reader and the NGSIM-layout `.mat` adapter: any bytes must give a
//! file or a `DataError`, never a panic, and a file that parses must build samples without a
//! panic. Seed it with the fixtures: `cp ../crates/nest-data/tests/fixtures/ngsim/*.mat
//! corpus/ngsim_mat/`.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use nest_data::ngsim::{NgsimMat, parse_mat};
use nest_data::{Dataset, SampleSpec, Split};

fuzz_target!(|data: &[u8]| {
    let Ok(file) = parse_mat(Path::new("fuzz.mat"), data, Split::Test) else { return };
    let Ok(ds) = NgsimMat::from_parsed(vec![file], &SampleSpec::ngsim()) else { return };
    for i in 0..ds.len().min(8) {
        let _ = ds.get(i);
    }
});
