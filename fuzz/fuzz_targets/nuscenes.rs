//! Fuzzes the nuScenes JSON readers: the input is split at 0xFF bytes into the scene, sample,
//! sample_annotation, instance, category and log tables, prediction_scenes.json and a map
//! expansion file; any bytes must parse or give a `DataError`, never panic, and parts that parse
//! must build a dataset and its samples (lanes discretised) without a panic.
#![no_main]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use libfuzzer_sys::fuzz_target;
use nest_data::nuscenes::{
    MapExpansion, Nuscenes, NuscenesOptions, Parts, Tables, parse_prediction_scenes, parse_table,
};
use nest_data::{Dataset, SampleSpec, Split};

fuzz_target!(|data: &[u8]| {
    let parts: Vec<&[u8]> = data.splitn(8, |&b| b == 0xFF).collect();
    let part = |i: usize| parts.get(i).copied().unwrap_or(b"[]");
    let map_path = Path::new("maps/expansion/singapore-onenorth.json");
    let map = MapExpansion::parse(map_path, part(7));
    if let Ok(m) = &map {
        let _ = m.lanes(1.0);
    }
    let dir = PathBuf::from("v1.0-mini");
    let table = |name: &str| dir.join(format!("{name}.json"));
    let (Ok(scene), Ok(sample), Ok(sample_annotation), Ok(instance), Ok(category), Ok(log)) = (
        parse_table(&table("scene"), part(0)),
        parse_table(&table("sample"), part(1)),
        parse_table(&table("sample_annotation"), part(2)),
        parse_table(&table("instance"), part(3)),
        parse_table(&table("category"), part(4)),
        parse_table(&table("log"), part(5)),
    ) else {
        return;
    };
    let Ok(prediction) = parse_prediction_scenes(Path::new("prediction_scenes.json"), part(6))
    else {
        return;
    };
    let names: Vec<String> = prediction.keys().cloned().collect();
    let mut maps = BTreeMap::new();
    if let Ok(m) = map {
        maps.insert("singapore-onenorth".to_string(), m);
    }
    let parts = Parts {
        version: "v1.0-mini".into(),
        tables: Tables {
            dir,
            scene,
            sample,
            sample_annotation,
            instance,
            category,
            log: Some(log),
        },
        prediction,
        maps,
        missing_files: Vec::new(),
        files: 8,
    };
    let Ok(ds) = Nuscenes::from_parts(
        parts,
        &names,
        Split::Train,
        &SampleSpec::nuscenes(),
        &NuscenesOptions::default(),
    ) else {
        return;
    };
    for i in 0..ds.len().min(16) {
        let _ = ds.get(i);
    }
});
