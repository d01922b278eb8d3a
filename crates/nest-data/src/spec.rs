//! `SampleSpec`: how samples are cut from scenes (history and future lengths, sampling rate,
//! perception range, padding sizes), with the named presets of the field's protocols.

use serde::{Deserialize, Serialize};

use crate::error::{DataError, Result};

/// Where the agents' velocity and acceleration features come from ([`crate::sample`],
/// "Kinematics").
///
/// JSON: `"recorded"`, `"differenced"` or `{"smoothed": {"window_s": 1.0}}`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Kinematics {
    /// The recorded columns where the dataset has them (highD's `xVelocity`, ...), else
    /// finite differences of the positions over the sampled steps. Every spec before issue 32.
    #[default]
    Recorded,
    /// Finite differences of the positions over the sampled steps (and of those velocities),
    /// as [`Kinematics::Recorded`] takes them where a dataset records no velocities, whatever
    /// the dataset records: the same estimator on a simulator's exact states and on real
    /// tracker output, so that a model trained on generated data with measurement noise sees
    /// features as noisy as real data gives it (and starts from the velocity the
    /// constant-velocity baseline uses).
    Differenced,
    /// From the positions alone, whatever the dataset records: at each observed step a
    /// least-squares quadratic `p(t) = p + v t + a t² / 2` through the track's positions at its
    /// native rate in the last `window_s` seconds up to that step (causal: nothing after the
    /// step is read), whose `v` and `a` are the features; the smoothing of the NGSIM / highD
    /// preprocessing of the literature, which takes the same estimate from real tracker output
    /// and from a simulator's exact states. Fewer than three positions in the window: the
    /// finite differences of [`Kinematics::Recorded`]'s fallback. `window_s` finite and > 0.
    Smoothed {
        /// The fit's window, seconds.
        window_s: f64,
    },
}

/// How samples are built.
///
/// `history` counts the observed steps *including* the current one (`T_h`), `future` the
/// predicted steps after it (`T_f`); steps are `1 / rate_hz` seconds apart.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleSpec {
    /// Observed steps including the current one, `T_h`.
    pub history: usize,
    /// Predicted steps, `T_f`.
    pub future: usize,
    /// Sampling rate of the steps, Hz.
    pub rate_hz: f64,
    /// Surrounding agents are kept when within this distance (metres) of the target's current
    /// position at some observed step.
    pub range_m: f64,
    /// Maximum number of agents per sample including the target, `N`.
    pub max_agents: usize,
    /// Maximum number of lanes per sample, `L`.
    pub max_lanes: usize,
    /// Points per lane after resampling, `P`.
    pub lane_points: usize,
    /// The map extent lanes are clipped to, in the target frame, metres:
    /// `[x_min, x_max, y_min, y_max]` with x along the target's heading and y to its left.
    /// `None`: the disc of radius `range_m`.
    #[serde(default)]
    pub lane_extent: Option<[f64; 4]>,
    /// Where velocities and accelerations come from. Default [`Kinematics::Recorded`].
    #[serde(default)]
    pub kinematics: Kinematics,
}

impl SampleSpec {
    /// ETH/UCY (Social-GAN protocol): 2.5 Hz, 8 observed -> 12 predicted.
    pub fn eth_ucy() -> Self {
        SampleSpec {
            history: 8,
            future: 12,
            rate_hz: 2.5,
            range_m: 1e9,
            max_agents: 128,
            max_lanes: 0,
            lane_points: 0,
            lane_extent: None,
            kinematics: Kinematics::Recorded,
        }
    }

    /// highD (CS-LSTM family): 5 Hz, 3 s -> 5 s (16 observed steps including the current one,
    /// 25 predicted).
    pub fn highd() -> Self {
        SampleSpec {
            history: 16,
            future: 25,
            rate_hz: 5.0,
            range_m: 100.0,
            max_agents: 32,
            max_lanes: 8,
            lane_points: 20,
            lane_extent: None,
            kinematics: Kinematics::Recorded,
        }
    }

    /// NGSIM (CS-LSTM family): as [`SampleSpec::highd`].
    pub fn ngsim() -> Self {
        Self::highd()
    }

    /// nuScenes prediction: 2 Hz, 4 past + current -> 12 (6 s); lanes in the common map extent
    /// of 20 m behind to 80 m ahead and 50 m to either side of the target.
    pub fn nuscenes() -> Self {
        SampleSpec {
            history: 5,
            future: 12,
            rate_hz: 2.0,
            range_m: 60.0,
            max_agents: 48,
            max_lanes: 64,
            lane_points: 20,
            lane_extent: Some([-20.0, 80.0, -50.0, 50.0]),
            kinematics: Kinematics::Recorded,
        }
    }

    /// Argoverse 2 motion forecasting: 10 Hz, 50 observed -> 60 predicted.
    pub fn av2() -> Self {
        SampleSpec {
            history: 50,
            future: 60,
            rate_hz: 10.0,
            range_m: 100.0,
            max_agents: 64,
            max_lanes: 128,
            lane_points: 20,
            lane_extent: None,
            kinematics: Kinematics::Recorded,
        }
    }

    /// Argoverse 1.1 motion forecasting: 10 Hz, 20 observed -> 30 predicted (2 s -> 3 s), no
    /// map (the map-free setting); agents within 50 m of the target at some observed step,
    /// the nearest 31 besides it.
    pub fn argoverse1() -> Self {
        SampleSpec {
            history: 20,
            future: 30,
            rate_hz: 10.0,
            range_m: 50.0,
            max_agents: 32,
            max_lanes: 0,
            lane_points: 0,
            lane_extent: None,
            kinematics: Kinematics::Recorded,
        }
    }

    /// A preset by name (`eth_ucy`, `highd`, `ngsim`, `nuscenes`, `av2`, `argoverse1`).
    ///
    /// # Errors
    /// [`DataError::InvalidConfig`] for an unknown name.
    pub fn preset(name: &str) -> Result<Self> {
        match name {
            "eth_ucy" => Ok(Self::eth_ucy()),
            "highd" => Ok(Self::highd()),
            "ngsim" => Ok(Self::ngsim()),
            "nuscenes" => Ok(Self::nuscenes()),
            "av2" => Ok(Self::av2()),
            "argoverse1" => Ok(Self::argoverse1()),
            other => Err(DataError::InvalidConfig {
                what: "sample spec",
                field: "preset",
                reason: format!("unknown preset {other:?}"),
            }),
        }
    }

    /// Seconds between steps.
    pub fn dt(&self) -> f64 {
        1.0 / self.rate_hz
    }

    /// Checks that the values make sense.
    ///
    /// # Errors
    /// [`DataError::InvalidConfig`] naming the field.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &'static str, reason: &str| {
            Err(DataError::InvalidConfig {
                what: "sample spec",
                field,
                reason: reason.to_string(),
            })
        };
        if self.history == 0 {
            return bad("history", "need at least the current step");
        }
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0) {
            return bad("rate_hz", "must be positive and finite");
        }
        if self.range_m.is_nan() || self.range_m <= 0.0 {
            return bad("range_m", "must be positive");
        }
        if self.max_agents == 0 {
            return bad("max_agents", "must hold at least the target");
        }
        if self.max_lanes > 0 && self.lane_points < 2 {
            return bad("lane_points", "lanes need at least 2 points");
        }
        if let Some([x0, x1, y0, y1]) = self.lane_extent {
            if !(x0.is_finite() && x1.is_finite() && y0.is_finite() && y1.is_finite())
                || x0 >= x1
                || y0 >= y1
            {
                return bad(
                    "lane_extent",
                    "must be finite [x_min, x_max, y_min, y_max] with min < max",
                );
            }
        }
        if let Kinematics::Smoothed { window_s } = self.kinematics
            && !(window_s.is_finite() && window_s > 0.0)
        {
            return bad(
                "kinematics",
                "the smoothing window must be finite and > 0 s",
            );
        }
        Ok(())
    }
}
