//! The dataset presets of `NestConfig` are the settings the shipped checkpoints were trained
//! with: `weights/eth_ucy-groups.json` (the ETH/UCY folds; zara1 with `weights/eth_ucy-zara1.json`,
//! the same settings with a 5 m anchored kernel and the relative readout) and
//! `weights/highway-groups.json`
//! (the highway models; `weights/argoverse1.json`, the same with 20 → 30 steps and issue 32's
//! mode loss, the Argoverse 1 model), read as a user's `--config` file is, and the configuration recorded in
//! each shipped checkpoint. A user who trains with `cargo xtask train --dataset eth_ucy` and no
//! `--config` then gets the model of the shipped tables, not the one from before issue 12 (for
//! zara1 the shipped file is trained with `--config weights/eth_ucy-zara1.json`, as
//! `weights/train.sh` does).

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use candle_core::Device;
use common::root;
use nest::model::{ANCHOR_SIGMA, Ablation, Checkpoint, Clustering, NestConfig};

fn settings(file: &str) -> NestConfig {
    let path = root().join("weights").join(file);
    NestConfig::from_json(&std::fs::read_to_string(&path).unwrap()).unwrap()
}

#[test]
fn presets_equal_the_settings_files_of_the_shipped_checkpoints() {
    assert_eq!(NestConfig::eth_ucy(), settings("eth_ucy-groups.json"));
    assert_eq!(NestConfig::highway(), settings("highway-groups.json"));
    assert_eq!(NestConfig::argoverse1(), settings("argoverse1.json"));
    // Its seed study's settings: the same network without the central mode and the distance
    // target.
    assert_eq!(
        NestConfig {
            mode_target: nest::model::ModeTarget::Winner,
            central_mode_weight: 0.0,
            ..NestConfig::argoverse1()
        },
        settings("argoverse1-study.json")
    );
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
            clustering: Clustering::Anchored { sigma: 5.0 },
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
    assert_eq!(
        NestConfig::eth_ucy().clustering,
        Clustering::Anchored {
            sigma: ANCHOR_SIGMA
        }
    );
    assert_eq!(ANCHOR_SIGMA, 10.0);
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
    // The Argoverse 1 model, written by this trainer in format 2.
    let ckpt = Checkpoint::read(root().join("weights/argoverse1.safetensors"), &device).unwrap();
    assert_eq!(ckpt.config, NestConfig::argoverse1());
    assert_eq!(ckpt.config, settings("argoverse1.json"));
    assert_eq!(ckpt.metadata()["format_version"], "2");
    assert_eq!(ckpt.metadata()["run.dataset"], "argoverse1");
}

/// Every preset validates, and `Default` is the settings the shipped checkpoints share: the
/// ETH/UCY preset is the default with the dataset's sizes and `K` alone.
#[test]
fn presets_validate_and_the_default_is_what_weights_ships() {
    let d = NestConfig::default();
    assert_eq!(NestConfig::from_json("{}").unwrap(), d);
    assert_eq!(
        NestConfig::eth_ucy(),
        NestConfig {
            modes: 20,
            max_agents: Some(16),
            t_h: 8,
            t_f: 12,
            ..d.clone()
        }
    );
    assert_eq!(NestConfig::nuscenes(), d);
    for preset in [
        NestConfig::eth_ucy(),
        NestConfig::nuscenes(),
        NestConfig::highway(),
        NestConfig::argoverse1(),
        NestConfig::argoverse2(),
    ] {
        preset.validate().unwrap();
    }
}

/// The shipped checkpoints are of format 1 and stay byte for byte as trained: their flat
/// configuration folds into this schema (checked above against the presets), and the format-1
/// text of a preset, as the shipped files hold it, folds into the preset itself.
#[test]
fn the_shipped_checkpoints_are_of_format_1_and_fold_into_the_presets() {
    for (file, expected) in [
        ("eth_ucy-eth", NestConfig::eth_ucy()),
        ("eth_ucy-zara1", settings("eth_ucy-zara1.json")),
        ("highway", NestConfig::highway()),
    ] {
        let path = root().join(format!("weights/{file}.safetensors"));
        let ckpt = Checkpoint::read(&path, &Device::Cpu).unwrap();
        assert_eq!(ckpt.metadata()["format_version"], "1", "{file}");
        let json = &ckpt.metadata()["config"];
        assert!(json.contains("\"clustering_score\""), "{file}: {json}");
        // The flat text folds into the settings the file was trained with (written by hand in
        // the presets and the format-2 settings files, not by the reader).
        assert_eq!(NestConfig::from_v1_json(json).unwrap(), expected, "{file}");
        // This build's reader names the format of such a text instead of misreading it.
        let err = NestConfig::from_json(json).unwrap_err().to_string();
        assert!(err.contains("format 1"), "{err}");
    }
}

/// The ETH/UCY folds of issue 32 (`weights/eth_ucy-central-<fold>.safetensors`) were trained
/// with `weights/eth_ucy-central.json` (zara1: `weights/eth_ucy-central-zara1.json`), which
/// are the shipped folds' settings with the central mode (weight 3, half of the mode
/// probabilities' target on it) and the distance target (`T` = 0.5 m) and nothing else.
#[test]
fn the_central_mode_folds_differ_from_the_shipped_settings_in_the_mode_loss_alone() {
    let device = Device::Cpu;
    let with_loss = |base: NestConfig| NestConfig {
        mode_target: nest::model::ModeTarget::Distance { temperature: 0.5 },
        central_mode_weight: 3.0,
        central_mode_mass: 0.5,
        ..base
    };
    assert_eq!(
        settings("eth_ucy-central.json"),
        with_loss(settings("eth_ucy-groups.json"))
    );
    assert_eq!(
        settings("eth_ucy-central-zara1.json"),
        with_loss(settings("eth_ucy-zara1.json"))
    );
    for fold in ["eth", "hotel", "univ", "zara1", "zara2"] {
        let path = root().join(format!("weights/eth_ucy-central-{fold}.safetensors"));
        let ckpt = Checkpoint::read(&path, &device).unwrap();
        let own = if fold == "zara1" {
            "eth_ucy-central-zara1.json"
        } else {
            "eth_ucy-central.json"
        };
        assert_eq!(ckpt.config, settings(own), "{fold}");
    }
}
