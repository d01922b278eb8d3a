//! MOBIL lane changes, "Minimizing Overall Braking Induced by Lane changes" (Kesting, Treiber &
//! Helbing 2007), with a keep-right bias.
//!
//! For a driver `c` considering a change, `o` its current follower and `n` its follower after
//! the change, with accelerations `a` now and `ã` after the change (all from the IDM), the
//! change is made when it is
//!
//! ```text
//! safe:       ã_n ≥ −b_safe  and  ã_c ≥ −b_safe
//! incentive:  ã_c − a_c + p (ã_n − a_n + ã_o − a_o) ± Δa_bias > Δa_th
//! ```
//!
//! with `+Δa_bias` for a change to the right and `−Δa_bias` to the left (the keep-right rule of
//! Treiber & Kesting, *Traffic Flow Dynamics*, §14.3). An absent follower contributes 0 to both
//! its terms.

use serde::{Deserialize, Serialize};

/// Parameters of one MOBIL driver.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MobilParams {
    /// Politeness factor `p` (0 selfish, 1 altruistic).
    pub politeness: f64,
    /// Changing threshold `Δa_th` (m/s²).
    pub threshold: f64,
    /// Keep-right bias `Δa_bias` (m/s²): added to right changes, subtracted from left ones.
    pub bias_right: f64,
    /// Safe deceleration `b_safe` (m/s², positive) the new follower and the driver may face.
    pub b_safe: f64,
}

impl Default for MobilParams {
    /// `p = 0.2`, `Δa_th = 0.1`, `Δa_bias = 0.3`, `b_safe = 4` (Kesting et al. 2007, Table 1).
    fn default() -> Self {
        Self {
            politeness: 0.2,
            threshold: 0.1,
            bias_right: 0.3,
            b_safe: 4.0,
        }
    }
}

/// The side of a lane change, relative to the driving direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Side {
    /// Towards the median (overtaking lane).
    Left,
    /// Away from the median.
    Right,
}

/// The six IDM accelerations (m/s²) that MOBIL weighs; `ã` are those after the change.
/// Absent followers have `0.0` in both of their fields.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LaneChangeAccelerations {
    /// `a_c`: the driver in its current lane.
    pub driver: f64,
    /// `ã_c`: the driver behind its leader in the target lane.
    pub driver_after: f64,
    /// `a_n`: the target lane's follower behind its current leader.
    pub new_follower: f64,
    /// `ã_n`: the target lane's follower behind the driver.
    pub new_follower_after: f64,
    /// `a_o`: the current follower behind the driver.
    pub old_follower: f64,
    /// `ã_o`: the current follower behind the driver's current leader.
    pub old_follower_after: f64,
}

impl MobilParams {
    /// `ã_c − a_c + p (ã_n − a_n + ã_o − a_o)`, without the bias.
    pub fn incentive(&self, acc: &LaneChangeAccelerations) -> f64 {
        acc.driver_after - acc.driver
            + self.politeness
                * (acc.new_follower_after - acc.new_follower + acc.old_follower_after
                    - acc.old_follower)
    }

    /// The safety criterion `ã_n ≥ −b_safe` and `ã_c ≥ −b_safe`.
    pub fn is_safe(&self, acc: &LaneChangeAccelerations) -> bool {
        acc.new_follower_after >= -self.b_safe && acc.driver_after >= -self.b_safe
    }

    /// The incentive including the bias of `side` minus the threshold: the change is wanted
    /// when this is positive.
    pub fn advantage(&self, acc: &LaneChangeAccelerations, side: Side) -> f64 {
        let bias = match side {
            Side::Right => self.bias_right,
            Side::Left => -self.bias_right,
        };
        self.incentive(acc) + bias - self.threshold
    }

    /// Whether MOBIL changes lane: safe and with a positive [`Self::advantage`].
    pub fn accepts(&self, acc: &LaneChangeAccelerations, side: Side) -> bool {
        self.is_safe(acc) && self.advantage(acc, side) > 0.0
    }
}
