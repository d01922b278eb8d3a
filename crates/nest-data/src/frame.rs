//! The target-centric frame: origin at the target's last observed position, x axis along its
//! heading. `local = R(−θ) (world − origin)`, `world = R(θ) local + origin`.

use serde::{Deserialize, Serialize};

/// A 2-D rigid transform between world and target-centric coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Frame2 {
    /// World position of the local origin (the target's current position), metres.
    pub origin: [f64; 2],
    /// World heading of the local x axis, radians counter-clockwise from world +x.
    pub heading: f64,
}

impl Frame2 {
    /// The frame at `origin` with its x axis at `heading`.
    pub fn new(origin: [f64; 2], heading: f64) -> Self {
        Frame2 { origin, heading }
    }

    /// World point to local coordinates.
    pub fn to_local(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.heading.sin_cos();
        let (dx, dy) = (p[0] - self.origin[0], p[1] - self.origin[1]);
        [c * dx + s * dy, -s * dx + c * dy]
    }

    /// World vector (velocity, acceleration) to local coordinates: rotation only.
    pub fn vec_to_local(&self, v: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.heading.sin_cos();
        [c * v[0] + s * v[1], -s * v[0] + c * v[1]]
    }

    /// Local point to world coordinates.
    pub fn to_world(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.heading.sin_cos();
        [
            c * p[0] - s * p[1] + self.origin[0],
            s * p[0] + c * p[1] + self.origin[1],
        ]
    }
}
