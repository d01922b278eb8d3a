//! Arcline paths of the nuScenes map expansion and their discretisation into centreline poses.
//!
//! An `arcline_path_3` record is a Dubins-type path of three segments from `start_pose`
//! `[x, y, yaw]` (global metres, radians counter-clockwise from +x): `shape` is a word of three
//! letters, `L` (a left turn: an arc of curvature `+1 / radius`), `R` (a right turn, `−1 / radius`)
//! or `S` (straight, curvature 0), and `segment_length` the arc length of each segment, metres
//! (`LSR` with `radius` 999.999 is how the map writes a nearly straight lane). `end_pose` repeats
//! where the path ends and is not needed.
//!
//! # Motion along a segment
//! From pose `(x, y, θ)`, a segment of curvature `κ` travelled for arc length `s` is, in the
//! frame of the pose, `(sin(κs) / κ, (1 − cos(κs)) / κ)` with the heading turned by `κs`
//! (the straight limit `(s, 0)` for `|κ| < 10⁻⁶`, the threshold the devkit uses too); rotated
//! by `θ` and added to `(x, y)` it is the pose in the global frame.
//!
//! # Discretisation
//! As the devkit's `arcline_path_utils.discretize` defines the points (the maths is rewritten
//! here from the definition above, not transcribed): a path of length
//! `L = Σ segment_length` gets `n = max(⌈L / resolution⌉ + 1, 2)` poses at the arc lengths
//! `s_k = k · L / (n − 1)`, `k = 0 … n − 1`, both ends included, so the spacing is at most the
//! resolution. A lane (a list of paths) is the concatenation of its paths' poses
//! (`discretize_lane`): consecutive paths share their end / start point, which then appears
//! twice, as in the devkit. At most [`MAX_PATH_POINTS`] poses are made per path (the spacing
//! grows beyond that).
//!
//! # Shapes
//! A discretised path or lane is `[P, 3]` poses `[x, y, yaw]`, yaw wrapped to `[−π, π)`.

use serde::Deserialize;

/// Curvatures below this are treated as straight.
pub const STRAIGHT_CURVATURE: f64 = 1e-6;
/// Most poses made for one path.
pub const MAX_PATH_POINTS: usize = 100_000;

/// One `arcline_path_3` record.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct ArclinePath {
    /// `[x, y, yaw]` where the path starts.
    pub start_pose: [f64; 3],
    /// `[x, y, yaw]` where the path ends (informative).
    #[serde(default)]
    pub end_pose: Option<[f64; 3]>,
    /// The Dubins word: three letters of `L`, `S`, `R`.
    pub shape: String,
    /// Turning radius of the `L` / `R` segments, metres.
    pub radius: f64,
    /// Arc length of each segment, metres.
    pub segment_length: [f64; 3],
}

impl ArclinePath {
    /// Checks the values: finite start pose, shape of three `L` / `S` / `R` letters, positive
    /// finite radius, finite non-negative segment lengths. Returns the field and the problem.
    ///
    /// # Errors
    /// `(field, message)` for the first bad value.
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        if self.start_pose.iter().any(|v| !v.is_finite()) {
            return Err(("start_pose", format!("{:?} is not finite", self.start_pose)));
        }
        if self.shape.len() != 3 || !self.shape.bytes().all(|b| matches!(b, b'L' | b'S' | b'R')) {
            return Err((
                "shape",
                format!("{:?} is not three letters of L, S, R", self.shape),
            ));
        }
        if !(self.radius.is_finite() && self.radius > 0.0) {
            return Err((
                "radius",
                format!("{} is not a positive finite radius", self.radius),
            ));
        }
        if self
            .segment_length
            .iter()
            .any(|l| !(l.is_finite() && *l >= 0.0))
        {
            return Err((
                "segment_length",
                format!("{:?} is not three finite lengths >= 0", self.segment_length),
            ));
        }
        if !self.length().is_finite() {
            return Err(("segment_length", "the total length overflows".into()));
        }
        Ok(())
    }

    /// Total arc length, metres.
    pub fn length(&self) -> f64 {
        self.segment_length.iter().sum()
    }

    /// Signed curvature of each segment (`+1 / radius` for `L`, `−1 / radius` for `R`, 0 for
    /// `S` or any other letter).
    pub fn curvatures(&self) -> [f64; 3] {
        let mut out = [0.0; 3];
        for (k, b) in out.iter_mut().zip(self.shape.bytes()) {
            *k = match b {
                b'L' => 1.0 / self.radius,
                b'R' => -1.0 / self.radius,
                _ => 0.0,
            };
        }
        out
    }

    /// The pose `[x, y, yaw]` at arc length `s` (clamped to `[0, L]`).
    pub fn pose_at(&self, s: f64) -> [f64; 3] {
        let kappa = self.curvatures();
        let mut pose = self.start_pose;
        let mut rest = s.clamp(0.0, self.length());
        for (i, (&len, &k)) in self.segment_length.iter().zip(&kappa).enumerate() {
            if rest <= len || i == 2 {
                pose = advance(pose, k, rest.min(len));
                break;
            }
            pose = advance(pose, k, len);
            rest -= len;
        }
        [pose[0], pose[1], wrap(pose[2])]
    }

    /// The poses at `resolution` metres or finer (see the [module docs](self)); a resolution
    /// that is not positive and finite gives the two end poses.
    pub fn discretize(&self, resolution: f64) -> Vec<[f64; 3]> {
        let length = self.length();
        let n = if resolution.is_finite() && resolution > 0.0 {
            let steps = (length / resolution).ceil();
            if steps.is_finite() {
                (steps.max(0.0).min(MAX_PATH_POINTS as f64) as usize + 1).clamp(2, MAX_PATH_POINTS)
            } else {
                MAX_PATH_POINTS
            }
        } else {
            2
        };
        let spacing = length / (n - 1) as f64;
        (0..n).map(|k| self.pose_at(k as f64 * spacing)).collect()
    }
}

/// The poses of a lane, its paths' discretisations one after the other.
pub fn discretize_lane(paths: &[ArclinePath], resolution: f64) -> Vec<[f64; 3]> {
    paths
        .iter()
        .flat_map(|p| p.discretize(resolution))
        .collect()
}

/// Travels `s` metres from `pose` on a segment of curvature `k`.
fn advance(pose: [f64; 3], k: f64, s: f64) -> [f64; 3] {
    let (dx, dy, dtheta) = if k.abs() < STRAIGHT_CURVATURE {
        (s, 0.0, 0.0)
    } else {
        let a = k * s;
        (a.sin() / k, (1.0 - a.cos()) / k, a)
    };
    let (sin, cos) = pose[2].sin_cos();
    [
        pose[0] + cos * dx - sin * dy,
        pose[1] + sin * dx + cos * dy,
        pose[2] + dtheta,
    ]
}

/// An angle in `[−π, π)`.
fn wrap(a: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    (a + std::f64::consts::PI).rem_euclid(two_pi) - std::f64::consts::PI
}
