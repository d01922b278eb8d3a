//! Fuzzes the Argoverse 1 sequence reader: any bytes must give a sequence or a `DataError`,
//! never a panic, and a sequence that parses must build its samples (with the extra targets)
//! without a panic.
#![no_main]

use std::path::{Path, PathBuf};

use libfuzzer_sys::fuzz_target;
use nest_data::argoverse1::{Argoverse1, Argoverse1Options, parse_sequence};
use nest_data::{Dataset, SampleSpec, Split};

fuzz_target!(|data: &[u8]| {
    let Ok(seq) = parse_sequence(data, Path::new("1.csv")) else { return };
    let options = Argoverse1Options { extra_targets: true };
    let Ok(ds) = Argoverse1::from_sequences(
        [(PathBuf::from("1.csv"), seq)],
        Split::Train,
        &SampleSpec::argoverse1(),
        &options,
    ) else {
        return;
    };
    for i in 0..ds.len().min(8) {
        let _ = ds.get(i);
    }
});
