//! The dataset presets of `NestConfig` are the settings the shipped checkpoints were trained
//! with: `weights/eth_ucy-groups.json` (the ETH/UCY folds; zara1 with `weights/eth_ucy-zara1.json`,
//! the same settings with a 5 m anchored kernel and the relative readout) and
//! `weights/highway-groups.json`
//! (the highway models), read as a user's `--config` file is, and the configuration recorded in
//! each shipped checkpoint. A user who trains with `cargo xtask train --dataset eth_ucy` and no
//! `--config` then gets the model of the shipped tables, not the one from before issue 12 (for
//! zara1 the shipped file is trained with `--config weights/eth_ucy-zara1.json`, as
//! `weights/train.sh` does).

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use candle_core::Device;
use common::root;
use nest::model::{Ablation, Checkpoint, NestConfig};

fn settings(file: &str) -> NestConfig {
    let path = root().join("weights").join(file);
    NestConfig::from_json(&std::fs::read_to_string(&path).unwrap()).unwrap()
}

#[test]
fn presets_equal_the_settings_files_of_the_shipped_checkpoints() {
    assert_eq!(NestConfig::eth_ucy(), settings("eth_ucy-groups.json"));
    assert_eq!(NestConfig::highway(), settings("highway-groups.json"));
}

/// `weights/highway-target.json` (the highway settings before the relative readout, with which
/// the not shipped D / E and target-only highway rows of weights/README.md were trained) differs
/// from the shipped highway settings in the readout alone.
#[test]
fn the_earlier_highway_settings_are_the_shipped_ones_with_the_target_readout() {
    assert_eq!(
        settings("highway-target.json"),
        NestConfig {
            readout: nest::model::Readout::Target,
            ..NestConfig::highway()
        }
    );
    assert_eq!(
        NestConfig::highway().readout,
        nest::model::Readout::TargetRelative
    );
}

/// `weights/eth_ucy-zara1.json` (the zara1 fold's settings, chosen on its validation split in
/// issue 12's tenth and eleventh sessions) is the ETH/UCY preset with the anchored kernel's `σ`
/// at 5 m instead of the default 10 m and the relative readout
/// ([`nest::model::Readout::TargetRelative`], the highway preset's) instead of the target's
/// own vertex, and nothing else; no other fold has a settings file of its own.
#[test]
fn the_zara1_settings_are_the_eth_ucy_preset_with_a_5_m_anchor_kernel_and_the_relative_readout() {
    assert_eq!(
        settings("eth_ucy-zara1.json"),
        NestConfig {
            anchor_sigma: Some(5.0),
            readout: nest::model::Readout::TargetRelative,
            ..NestConfig::eth_ucy()
        }
    );
    for fold in ["eth", "hotel", "univ", "zara2"] {
        assert!(
            !root().join(format!("weights/eth_ucy-{fold}.json")).exists(),
            "{fold}"
        );
    }
    assert_eq!(NestConfig::eth_ucy().anchor_sigma, None);
    assert_eq!(NestConfig::eth_ucy().anchor_sigma_m(), 10.0);
    assert_eq!(NestConfig::eth_ucy().readout, nest::model::Readout::Target);
}

#[test]
fn presets_equal_the_configuration_recorded_in_the_shipped_checkpoints() {
    let device = Device::Cpu;
    for fold in ["eth", "hotel", "univ", "zara1", "zara2"] {
        let path = root().join(format!("weights/eth_ucy-{fold}.safetensors"));
        let ckpt = Checkpoint::read(&path, &device).unwrap();
        // A fold's own settings file where one exists, as `weights/train.sh` picks it.
        let own = format!("eth_ucy-{fold}.json");
        let expected = if root().join("weights").join(&own).exists() {
            settings(&own)
        } else {
            NestConfig::eth_ucy()
        };
        assert_eq!(ckpt.config, expected, "{fold}");
    }
    for (file, ablation) in [
        ("highway", Ablation::Full),
        ("highway-ablation-A", Ablation::NoNeuromodulator),
        ("highway-ablation-B", Ablation::NoSmallWorld),
        ("highway-ablation-C", Ablation::PairwiseGraph),
    ] {
        let path = root().join(format!("weights/{file}.safetensors"));
        let ckpt = Checkpoint::read(&path, &device).unwrap();
        let expected = NestConfig {
            ablation,
            ..NestConfig::highway()
        };
        assert_eq!(ckpt.config, expected, "{file}");
    }
}

/// Every preset validates; a file without the fields of issue 12 still reads as it was written
/// (the defaults are those of the checkpoints before issue 12, not the presets').
#[test]
fn presets_validate_and_old_files_read_as_written() {
    let d = NestConfig::default();
    assert_eq!(NestConfig::from_json("{}").unwrap(), d);
    let e = NestConfig::eth_ucy();
    assert!(e.size_prior_weight > 0.0 && d.size_prior_weight == 0.0);
    assert!(e.beta_max < 1.0 && e.beta_min > 0.0);
    for preset in [
        NestConfig::eth_ucy(),
        NestConfig::nuscenes(),
        NestConfig::highway(),
        NestConfig::argoverse2(),
    ] {
        preset.validate().unwrap();
    }
}
