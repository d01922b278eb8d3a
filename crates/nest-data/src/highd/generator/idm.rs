//! The Intelligent Driver Model (Treiber, Hennecke & Helbing 2000) and the ballistic update
//! used to integrate it.
//!
//! With speed `v`, net gap `s` to the leader (front bumper to the leader's rear bumper) and
//! approach rate `Δv = v − v_leader`:
//!
//! ```text
//! a_IDM = a_max [ 1 − (v / v0)^δ − (s*(v, Δv) / s)² ]
//! s*(v, Δv) = s0 + max(0, v T + v Δv / (2 √(a_max b)))
//! ```
//!
//! On a free road the interaction term is dropped: `a_free = a_max [1 − (v / v0)^δ]`. The
//! `max(0, ·)` in the desired gap is the form of Treiber & Kesting, *Traffic Flow Dynamics*
//! (2013), §11.3; it only matters when the leader pulls away fast (`Δv < −2 T √(a_max b)`).
//! In the homogeneous steady state (`Δv = 0`, `a = 0`) the gap is
//! `s_e(v) = (s0 + v T) / √(1 − (v / v0)^δ)` for `v < v0`.

use serde::{Deserialize, Serialize};

/// The smallest gap (m) the formula is evaluated at; shorter gaps give the deceleration at it.
pub const MIN_GAP: f64 = 0.01;

/// Parameters of one IDM driver.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IdmParams {
    /// Desired speed `v0` (m/s).
    pub v0: f64,
    /// Desired time headway `T` (s).
    pub time_headway: f64,
    /// Minimum (jam) gap `s0` (m).
    pub s0: f64,
    /// Maximum acceleration `a_max` (m/s²).
    pub a_max: f64,
    /// Comfortable deceleration `b` (m/s², positive).
    pub b_comf: f64,
    /// Acceleration exponent `δ` (4 in the original paper).
    pub delta: f64,
}

impl Default for IdmParams {
    /// Highway car of Treiber & Kesting (2013), Table 11.2: 120 km/h, 1.5 s, 2 m, 1 m/s², 1.5 m/s².
    fn default() -> Self {
        Self {
            v0: 120.0 / 3.6,
            time_headway: 1.5,
            s0: 2.0,
            a_max: 1.0,
            b_comf: 1.5,
            delta: 4.0,
        }
    }
}

impl IdmParams {
    /// The desired gap `s*(v, Δv) = s0 + max(0, v T + v Δv / (2 √(a_max b)))` (m).
    pub fn desired_gap(&self, v: f64, dv: f64) -> f64 {
        let dynamic = v * self.time_headway + v * dv / (2.0 * (self.a_max * self.b_comf).sqrt());
        self.s0 + dynamic.max(0.0)
    }

    /// The free-road acceleration `a_max [1 − (v / v0)^δ]` (m/s²).
    pub fn free_acceleration(&self, v: f64) -> f64 {
        self.a_max * (1.0 - (v.max(0.0) / self.v0).powf(self.delta))
    }

    /// The IDM acceleration behind a leader at net gap `gap` (m) with approach rate
    /// `dv = v − v_leader` (m/s). Gaps below [`MIN_GAP`] are evaluated at [`MIN_GAP`].
    pub fn acceleration(&self, v: f64, gap: f64, dv: f64) -> f64 {
        let ratio = self.desired_gap(v, dv) / gap.max(MIN_GAP);
        self.free_acceleration(v) - self.a_max * ratio * ratio
    }

    /// The homogeneous equilibrium gap `s_e(v) = (s0 + v T) / √(1 − (v / v0)^δ)`, `None` for
    /// `v ≥ v0` (no finite gap lets a driver keep its desired speed or more).
    pub fn equilibrium_gap(&self, v: f64) -> Option<f64> {
        let free = 1.0 - (v.max(0.0) / self.v0).powf(self.delta);
        (free > 0.0).then(|| (self.s0 + v.max(0.0) * self.time_headway) / free.sqrt())
    }

    /// The equilibrium speed `V_e(s)` at net gap `s`, the inverse of [`Self::equilibrium_gap`]
    /// (0 for `s ≤ s0`), by bisection on the monotone `s_e` to 1e-9 m/s.
    pub fn equilibrium_speed(&self, gap: f64) -> f64 {
        if gap <= self.s0 {
            return 0.0;
        }
        let (mut lo, mut hi) = (0.0, self.v0);
        while hi - lo > 1e-9 {
            let mid = 0.5 * (lo + hi);
            match self.equilibrium_gap(mid) {
                Some(s) if s <= gap => lo = mid,
                _ => hi = mid,
            }
        }
        lo
    }
}

/// One ballistic step of length `dt` from position `s` and speed `v` with constant
/// acceleration `a` (Treiber & Kanagaraj 2015): `v' = v + a dt`, `s' = s + v dt + a dt² / 2`;
/// if the speed would turn negative the vehicle stops within the step at `s − v² / (2a)`.
/// Returns `(s', v')`.
pub fn ballistic_update(s: f64, v: f64, a: f64, dt: f64) -> (f64, f64) {
    let v_new = v + a * dt;
    if v_new >= 0.0 {
        (s + v * dt + 0.5 * a * dt * dt, v_new)
    } else {
        (s - v * v / (2.0 * a), 0.0)
    }
}
