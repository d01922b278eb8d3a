//! The generator's configuration, its validation, presets and the road geometry it implies.

use serde::{Deserialize, Serialize};

use super::idm::IdmParams;
use crate::{DataError, Result};

/// The frame rate of the written recordings (Hz).
pub const FRAME_RATE: f64 = 25.0;

/// Mean length (m) of a generated car (uniform on 3.8..5.2 m).
pub const CAR_LENGTH_MEAN: f64 = 4.5;
/// Mean length (m) of a generated truck (uniform on 12..18 m).
pub const TRUCK_LENGTH_MEAN: f64 = 15.0;
/// Mean desired time headway (s) of a generated car (uniform on 1.0..1.7 s).
pub const CAR_TIME_HEADWAY_MEAN: f64 = 1.35;
/// Mean minimum gap (m) of a generated car (uniform on 1.5..2.5 m).
pub const CAR_S0_MEAN: f64 = 2.0;
/// Mean desired time headway (s) of a generated truck (uniform on 1.5..2.2 s).
pub const TRUCK_TIME_HEADWAY_MEAN: f64 = 1.85;
/// Mean minimum gap (m) of a generated truck (uniform on 2.5..3.5 m).
pub const TRUCK_S0_MEAN: f64 = 3.0;

/// Configuration of the highway traffic generator. Every field has a default
/// (`#[serde(default)]`); unknown fields are rejected.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GeneratorConfig {
    /// Lanes per driving direction (1..=6); the road has `2 × lanes` lanes.
    pub lanes: usize,
    /// Length of the recorded section along x (m), 420 like highD (50..=5000).
    pub section_length: f64,
    /// Recorded duration (s); the recording has `round(25 × duration)` frames.
    pub duration: f64,
    /// Target density ρ in vehicles per km and lane (0 < ρ ≤ 100): the road (section plus
    /// margins) is filled with ρ vehicles per km in every lane at the start of the warm-up, and
    /// vehicles arrive at the upstream end of each direction as a Poisson process of rate
    /// `lanes × ρ × V_e(ρ)`, where `V_e(ρ)` is the IDM equilibrium speed of the mean driver
    /// at the net gap `1/ρ − ℓ̄` (`ℓ̄` the class-mixed mean length). Above the critical density
    /// (maximum of `ρ V_e(ρ)`) the downstream end holds traffic at `V_e(ρ)`, a bottleneck.
    pub density: f64,
    /// Share of trucks among generated vehicles (0..=1).
    pub truck_share: f64,
    /// Lane width (m), 3.0..=5.0.
    pub lane_width: f64,
    /// Width of the median between the innermost markings of the two directions (m).
    pub median_width: f64,
    /// Image y (m) of the top marking of the upper carriageway.
    pub first_marking_y: f64,
    /// Speed limit (m/s) or `None` (written as `-1`): cars' desired speeds are then drawn around
    /// `1.05 ×` the limit, trucks' capped at it.
    pub speed_limit: Option<f64>,
    /// Mean desired speed of cars without a speed limit (m/s); drawn uniformly within ±15 %.
    pub car_desired_speed: f64,
    /// Mean desired speed of trucks (m/s); drawn uniformly within ±5 %.
    pub truck_desired_speed: f64,
    /// `locationId` written to the recording meta.
    pub location_id: u32,
    /// `month` written to the recording meta, `MM.YYYY`.
    pub month: String,
    /// `weekDay` written to the recording meta, `Mon` .. `Sun`.
    pub week_day: String,
    /// `startTime` written to the recording meta, `HH:MM`.
    pub start_time: String,
    /// Simulated time before frame 1 (s), letting the initial placement relax.
    pub warmup: f64,
    /// Simulated road before the recorded section in each direction (m).
    pub upstream_margin: f64,
    /// Simulated road after the recorded section in each direction (m).
    pub downstream_margin: f64,
    /// Integration steps per 25 Hz frame (1..=10): `dt = 0.04 s / substeps`.
    pub substeps: u32,
    /// Measurement noise on the written box positions ([`PositionNoise`]); `None` (the
    /// default, every recording before issue 32): the simulator's exact positions.
    pub position_noise: Option<PositionNoise>,
}

/// Tracker-like measurement noise added to the written `x`, `y` of every row (the recorded
/// velocities and accelerations stay the simulator's exact states): per track and coordinate a
/// stationary Gauss-Markov (AR(1)) error `e_t = ρ e_{t−1} + √(1 − ρ²) σ ξ_t`, `ξ_t ~ N(0, 1)`,
/// `ρ = exp(−Δt / τ)` at the 25 Hz frames (`τ = 0`: white noise), `e_0 ~ N(0, σ²)`. Real
/// trackers' errors are of that kind: a few centimetres to decimetres, correlated over frames,
/// which differencing turns into velocity and, above all, acceleration noise
/// ([`crate::Kinematics::Smoothed`] is the model side's answer).
///
/// JSON: `{"sigma_m": 0.05, "correlation_s": 0.1}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PositionNoise {
    /// `σ`, the stationary standard deviation of each coordinate's error (m), in `[0, 5]`.
    pub sigma_m: f64,
    /// `τ`, the error's correlation time (s), in `[0, 60]`; 0 is white noise.
    pub correlation_s: f64,
}

impl Default for GeneratorConfig {
    fn default() -> Self {
        Self {
            lanes: 3,
            section_length: 420.0,
            duration: 120.0,
            density: 15.0,
            truck_share: 0.15,
            lane_width: 3.75,
            median_width: 4.5,
            first_marking_y: 8.5,
            speed_limit: None,
            car_desired_speed: 120.0 / 3.6,
            truck_desired_speed: 24.0,
            location_id: 1,
            month: "09.2017".into(),
            week_day: "Tue".into(),
            start_time: "08:00".into(),
            warmup: 20.0,
            upstream_margin: 100.0,
            downstream_margin: 150.0,
            substeps: 1,
            position_noise: None,
        }
    }
}

fn invalid(field: &'static str, reason: impl Into<String>) -> DataError {
    DataError::InvalidConfig {
        what: "generator",
        field,
        reason: reason.into(),
    }
}

fn check_range(field: &'static str, value: f64, lo: f64, hi: f64) -> Result<()> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(invalid(field, format!("{value} is not within {lo}..={hi}")))
    }
}

fn digits(text: &str) -> bool {
    !text.is_empty() && text.bytes().all(|b| b.is_ascii_digit())
}

impl GeneratorConfig {
    /// Light free-flowing traffic: 8 vehicles per km and lane.
    pub fn light() -> Self {
        Self {
            density: 8.0,
            ..Self::default()
        }
    }

    /// Dense, congested traffic: 35 vehicles per km and lane, above the critical density, so
    /// the downstream bottleneck holds it near `V_e(35/km) ≈ 15 m/s`.
    pub fn dense() -> Self {
        Self {
            density: 35.0,
            ..Self::default()
        }
    }

    /// Checks every field; the error names the first offending one.
    pub fn validate(&self) -> Result<()> {
        if !(1..=6).contains(&self.lanes) {
            return Err(invalid(
                "lanes",
                format!("{} is not within 1..=6", self.lanes),
            ));
        }
        check_range("section_length", self.section_length, 50.0, 5000.0)?;
        check_range("duration", self.duration, 0.04, 7200.0)?;
        if !(self.density.is_finite() && self.density > 0.0 && self.density <= 100.0) {
            return Err(invalid(
                "density",
                format!("{} is not within (0, 100]", self.density),
            ));
        }
        check_range("truck_share", self.truck_share, 0.0, 1.0)?;
        check_range("lane_width", self.lane_width, 3.0, 5.0)?;
        check_range("median_width", self.median_width, 0.0, 50.0)?;
        check_range("first_marking_y", self.first_marking_y, 0.0, 1000.0)?;
        if let Some(limit) = self.speed_limit {
            check_range("speed_limit", limit, 5.0, 70.0)?;
        }
        check_range("car_desired_speed", self.car_desired_speed, 10.0, 60.0)?;
        check_range("truck_desired_speed", self.truck_desired_speed, 10.0, 40.0)?;
        let month = self.month.split_once('.');
        if !month.is_some_and(|(m, y)| {
            m.len() == 2
                && y.len() == 4
                && digits(m)
                && digits(y)
                && (1..=12).contains(&m.parse::<u32>().unwrap_or(0))
        }) {
            return Err(invalid("month", format!("{:?} is not MM.YYYY", self.month)));
        }
        if !["Mon", "Tue", "Wed", "Thu", "Fri", "Sat", "Sun"].contains(&self.week_day.as_str()) {
            return Err(invalid(
                "week_day",
                format!("{:?} is not Mon..Sun", self.week_day),
            ));
        }
        let time = self.start_time.split_once(':');
        if !time.is_some_and(|(h, m)| {
            h.len() == 2
                && m.len() == 2
                && digits(h)
                && digits(m)
                && h.parse::<u32>().unwrap_or(99) < 24
                && m.parse::<u32>().unwrap_or(99) < 60
        }) {
            return Err(invalid(
                "start_time",
                format!("{:?} is not HH:MM", self.start_time),
            ));
        }
        check_range("warmup", self.warmup, 0.0, 600.0)?;
        check_range("upstream_margin", self.upstream_margin, 0.0, 1000.0)?;
        check_range("downstream_margin", self.downstream_margin, 0.0, 1000.0)?;
        if !(1..=10).contains(&self.substeps) {
            return Err(invalid(
                "substeps",
                format!("{} is not within 1..=10", self.substeps),
            ));
        }
        if let Some(noise) = self.position_noise {
            check_range("position_noise.sigma_m", noise.sigma_m, 0.0, 5.0)?;
            check_range(
                "position_noise.correlation_s",
                noise.correlation_s,
                0.0,
                60.0,
            )?;
        }
        if self.equilibrium_speed() < 0.5 {
            return Err(invalid(
                "density",
                format!(
                    "{} vehicles/km/lane leaves the mean driver no moving equilibrium",
                    self.density
                ),
            ));
        }
        Ok(())
    }

    /// The y positions of the upper carriageway's `lanes + 1` markings, top to bottom.
    pub fn upper_lane_markings(&self) -> Vec<f64> {
        (0..=self.lanes)
            .map(|k| self.first_marking_y + k as f64 * self.lane_width)
            .collect()
    }

    /// The y positions of the lower carriageway's `lanes + 1` markings, top to bottom.
    pub fn lower_lane_markings(&self) -> Vec<f64> {
        let top = self.first_marking_y + self.lanes as f64 * self.lane_width + self.median_width;
        (0..=self.lanes)
            .map(|k| top + k as f64 * self.lane_width)
            .collect()
    }

    /// Number of frames, `round(25 × duration)` (at least 1).
    pub fn frames(&self) -> u32 {
        ((self.duration * 25.0).round() as u32).max(1)
    }

    /// The class-mixed mean vehicle length `ℓ̄` (m).
    pub fn mean_length(&self) -> f64 {
        (1.0 - self.truck_share) * CAR_LENGTH_MEAN + self.truck_share * TRUCK_LENGTH_MEAN
    }

    /// The mean driver that defines the inflow: the mean car desired speed and the
    /// class-mixed means of `T`, `s0`, `a_max` and `b` (`δ = 4`).
    pub fn mean_driver(&self) -> IdmParams {
        let v0 = match self.speed_limit {
            Some(limit) => 1.05 * limit,
            None => self.car_desired_speed,
        };
        let mix = |car: f64, truck: f64| (1.0 - self.truck_share) * car + self.truck_share * truck;
        IdmParams {
            v0,
            time_headway: mix(CAR_TIME_HEADWAY_MEAN, TRUCK_TIME_HEADWAY_MEAN),
            s0: mix(CAR_S0_MEAN, TRUCK_S0_MEAN),
            a_max: mix(1.4, 0.6),
            b_comf: mix(2.0, 1.25),
            delta: 4.0,
        }
    }

    /// `V_e(ρ)` (m/s) of [`Self::mean_driver`] at the configured density.
    pub fn equilibrium_speed(&self) -> f64 {
        self.equilibrium_speed_at(self.density)
    }

    fn equilibrium_speed_at(&self, density: f64) -> f64 {
        let gap = 1000.0 / density - self.mean_length();
        self.mean_driver().equilibrium_speed(gap)
    }

    /// The inflow per lane, `ρ V_e(ρ)` (vehicles per second).
    pub fn inflow_per_lane(&self) -> f64 {
        self.density / 1000.0 * self.equilibrium_speed()
    }

    /// The critical density (vehicles/km/lane) where `ρ V_e(ρ)` of the mean driver peaks,
    /// scanned in steps of 0.25 /km.
    pub fn critical_density(&self) -> f64 {
        let mut best = (0.0, 0.0);
        for k in 1..=400 {
            let rho = 0.25 * k as f64;
            let flow = rho * self.equilibrium_speed_at(rho);
            if flow > best.1 {
                best = (rho, flow);
            }
        }
        best.0
    }
}
