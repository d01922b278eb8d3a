//! Physics baselines: pure, seeded functions of one target's history.
//!
//! Each takes a [`History`] (positions `[T_h, 2]`, a validity mask, `dt`) and a horizon `T_f`
//! and returns [`Mode`]s of `T_f` points, step `j = 1..=T_f` at `j * dt` after the *present*
//! (the last history step, whether or not it is valid). Velocities are finite differences of
//! the last valid positions, divided by their true time gap (masked steps in between are
//! bridged); the extrapolation starts at the last valid position.
//!
//! * [`constant_velocity`]: `p(τ) = p₁ + v τ`, `v = (p₁ − p₀) / Δt`.
//! * [`constant_acceleration`]: `p(τ) = p₁ + v₁ τ + a τ² / 2` from three valid positions.
//! * [`ctrv`]: constant turn rate `ω` and speed `s` (heading change between the last two
//!   velocities over their time gap), integrated in closed form.
//! * [`multimodal_cv`]: Schöller et al. (RA-L 2020) "OUR-S": `K` constant-velocity modes, the
//!   velocity rotated by `δθ ~ N(0, σ_θ²)` (25° in the paper) and scaled by `1 + ε`,
//!   `ε ~ N(0, σ_v²)` (0 in the paper), all modes equally probable (best-of-K).
//!
//! With fewer valid positions than a model needs it falls back: CA and CTRV to CV with two,
//! everything to a stationary prediction with one; none is an error. They are independent of
//! nest-data: a predictor wrapper over its samples only has to build a [`History`].

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{EvalError, Result};
use crate::metrics::Mode;

/// The observed past of one target.
#[derive(Debug, Clone, PartialEq)]
pub struct History {
    positions: Vec<[f64; 2]>,
    valid: Vec<bool>,
    dt: f64,
}

impl History {
    /// A history of `positions` (oldest first, the last the present) with their validity;
    /// invalid positions are ignored, valid ones must be finite; `dt > 0`.
    pub fn new(positions: &[[f64; 2]], valid: &[bool], dt: f64) -> Result<Self> {
        if positions.len() != valid.len() {
            return Err(EvalError::Shape(format!(
                "{} history positions but {} validity flags",
                positions.len(),
                valid.len()
            )));
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(EvalError::Config(format!("dt must be > 0, got {dt}")));
        }
        if let Some(t) = (0..positions.len())
            .find(|&t| valid[t] && !(positions[t][0].is_finite() && positions[t][1].is_finite()))
        {
            return Err(EvalError::History(format!("position {t} is not finite")));
        }
        Ok(Self {
            positions: positions.to_vec(),
            valid: valid.to_vec(),
            dt,
        })
    }

    /// A history from optional positions (`None` = missing).
    pub fn from_optional(positions: &[Option<[f64; 2]>], dt: f64) -> Result<Self> {
        let xy: Vec<[f64; 2]> = positions.iter().map(|p| p.unwrap_or([0.0; 2])).collect();
        let valid: Vec<bool> = positions.iter().map(Option::is_some).collect();
        Self::new(&xy, &valid, dt)
    }

    /// Seconds between steps.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The indices of the last `n` valid steps, oldest first (fewer if there are fewer).
    fn last_valid(&self, n: usize) -> Vec<usize> {
        let mut idx: Vec<usize> = (0..self.valid.len())
            .rev()
            .filter(|&t| self.valid[t])
            .take(n)
            .collect();
        idx.reverse();
        idx
    }

    /// Velocity between steps `a < b` (m/s).
    fn velocity(&self, a: usize, b: usize) -> [f64; 2] {
        let gap = (b - a) as f64 * self.dt;
        let (pa, pb) = (self.positions[a], self.positions[b]);
        [(pb[0] - pa[0]) / gap, (pb[1] - pa[1]) / gap]
    }

    /// Seconds from the last valid step `last` to future step `j` (1-based).
    fn lead(&self, last: usize, j: usize) -> f64 {
        (self.valid.len() - 1 - last + j) as f64 * self.dt
    }
}

/// The motion state a baseline extrapolates.
struct State {
    /// Last valid step.
    last: usize,
    /// Position there.
    p: [f64; 2],
    /// Velocity at the last valid step, if two valid positions exist.
    v: Option<[f64; 2]>,
}

fn state(h: &History) -> Result<State> {
    let idx = h.last_valid(2);
    let Some(&last) = idx.last() else {
        return Err(EvalError::History("no valid position".into()));
    };
    Ok(State {
        last,
        p: h.positions[last],
        v: (idx.len() == 2).then(|| h.velocity(idx[0], idx[1])),
    })
}

fn extrapolate(
    h: &History,
    last: usize,
    horizon: usize,
    f: impl Fn(f64) -> [f64; 2],
) -> Vec<[f64; 2]> {
    (1..=horizon).map(|j| f(h.lead(last, j))).collect()
}

/// Constant velocity: one mode, `p(τ) = p₁ + v τ` with `v` the velocity between the last two
/// valid positions (stationary with one valid position).
pub fn constant_velocity(history: &History, horizon: usize) -> Result<Vec<Mode>> {
    let s = state(history)?;
    let v = s.v.unwrap_or([0.0; 2]);
    let xy = extrapolate(history, s.last, horizon, |t| {
        [s.p[0] + v[0] * t, s.p[1] + v[1] * t]
    });
    Ok(vec![Mode::new(1.0, xy)])
}

/// Constant acceleration: one mode, `p(τ) = p₁ + v₁ τ + a τ² / 2`, from the last three valid
/// positions `q₀, q₁, q₂`: `v₀₁, v₁₂` their velocities, `a = (v₁₂ − v₀₁) / Δ` with `Δ` the time
/// between the two midpoints, `v₁ = v₁₂ + a · gap₁₂ / 2` (falls back to constant velocity).
pub fn constant_acceleration(history: &History, horizon: usize) -> Result<Vec<Mode>> {
    let idx = history.last_valid(3);
    if idx.len() < 3 {
        return constant_velocity(history, horizon);
    }
    let (i0, i1, i2) = (idx[0], idx[1], idx[2]);
    let dt = history.dt;
    let (va, vb) = (history.velocity(i0, i1), history.velocity(i1, i2));
    let mid = (i2 as f64 - i0 as f64) / 2.0 * dt;
    let a = [(vb[0] - va[0]) / mid, (vb[1] - va[1]) / mid];
    let half = (i2 - i1) as f64 * dt / 2.0;
    let v = [vb[0] + a[0] * half, vb[1] + a[1] * half];
    let p = history.positions[i2];
    let xy = extrapolate(history, i2, horizon, |t| {
        [
            p[0] + v[0] * t + 0.5 * a[0] * t * t,
            p[1] + v[1] * t + 0.5 * a[1] * t * t,
        ]
    });
    Ok(vec![Mode::new(1.0, xy)])
}

/// Wraps an angle to `(−π, π]`.
fn wrap(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut a = a % two_pi;
    if a > std::f64::consts::PI {
        a -= two_pi;
    } else if a <= -std::f64::consts::PI {
        a += two_pi;
    }
    a
}

/// Constant turn rate and velocity: one mode. `ω = wrap(θ₁₂ − θ₀₁) / Δ` from the headings of
/// the last two chords (Δ the time between their midpoints); heading `θ = θ₁₂ + ω g / 2` and
/// speed `s = ‖v₁₂‖ (ω g / 2) / sin(ω g / 2)` at the last valid step (`g` the last chord's time
/// gap: the exact inversion of a CTRV chord); `x(τ) = x₁ + s/ω (sin(θ + ωτ) − sin θ)`, `y(τ) = y₁ − s/ω (cos(θ + ωτ) − cos θ)`,
/// a straight line when `|ω| < 1e-9` rad/s (falls back to constant velocity with two valid
/// positions or a speed below 1e-9 m/s).
pub fn ctrv(history: &History, horizon: usize) -> Result<Vec<Mode>> {
    let idx = history.last_valid(3);
    if idx.len() < 3 {
        return constant_velocity(history, horizon);
    }
    let (i0, i1, i2) = (idx[0], idx[1], idx[2]);
    let dt = history.dt;
    let (va, vb) = (history.velocity(i0, i1), history.velocity(i1, i2));
    let speed = (vb[0] * vb[0] + vb[1] * vb[1]).sqrt();
    let speed_a = (va[0] * va[0] + va[1] * va[1]).sqrt();
    if speed < 1e-9 || speed_a < 1e-9 {
        return constant_velocity(history, horizon);
    }
    let mid = (i2 as f64 - i0 as f64) / 2.0 * dt;
    let omega = wrap(vb[1].atan2(vb[0]) - va[1].atan2(va[0])) / mid;
    // Under CTRV a chord over `gap` has direction `θ + ω gap / 2` and length
    // `2 s sin(ω gap / 2) / ω`: invert both exactly.
    let half = omega * (i2 - i1) as f64 * dt / 2.0;
    let theta = vb[1].atan2(vb[0]) + half;
    let speed = if half.abs() > 1e-9 {
        speed * half / half.sin()
    } else {
        speed
    };
    let p = history.positions[i2];
    let xy = extrapolate(history, i2, horizon, |t| {
        if omega.abs() < 1e-9 {
            [
                p[0] + speed * theta.cos() * t,
                p[1] + speed * theta.sin() * t,
            ]
        } else {
            let r = speed / omega;
            [
                p[0] + r * ((theta + omega * t).sin() - theta.sin()),
                p[1] - r * ((theta + omega * t).cos() - theta.cos()),
            ]
        }
    });
    Ok(vec![Mode::new(1.0, xy)])
}

/// Parameters of [`multimodal_cv`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MultiModalCv {
    /// Number of modes K (20 in the ETH/UCY best-of-20 protocol).
    pub modes: usize,
    /// Standard deviation of the heading perturbation, degrees (25 in Schöller et al.).
    pub heading_std_deg: f64,
    /// Standard deviation of the relative speed perturbation (0 in Schöller et al.; the speed
    /// factor `1 + ε` is clamped at 0).
    pub speed_std: f64,
}

impl Default for MultiModalCv {
    /// Schöller et al.'s OUR-S: 20 modes, 25°, no speed perturbation.
    fn default() -> Self {
        Self {
            modes: 20,
            heading_std_deg: 25.0,
            speed_std: 0.0,
        }
    }
}

/// A standard normal draw (Box-Muller on two uniform draws in `(0, 1]` and `[0, 1)`).
fn standard_normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1 = 1.0 - rng.random::<f64>();
    let u2 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Multi-modal constant velocity (Schöller et al. 2020, OUR-S): `K` modes of probability `1/K`,
/// mode `k` the constant-velocity extrapolation of `R(δθ_k) (1 + ε_k) v`, drawn from ChaCha8
/// seeded with `seed` (the same seed gives the same modes on every platform).
pub fn multimodal_cv(
    history: &History,
    horizon: usize,
    params: &MultiModalCv,
    seed: u64,
) -> Result<Vec<Mode>> {
    if params.modes == 0 {
        return Err(EvalError::Config(
            "multimodal_cv needs at least one mode".into(),
        ));
    }
    let usable = |x: f64| x.is_finite() && x >= 0.0;
    if !usable(params.heading_std_deg) || !usable(params.speed_std) {
        return Err(EvalError::Config(format!(
            "multimodal_cv: standard deviations must be finite and >= 0, got {params:?}"
        )));
    }
    let s = state(history)?;
    let v = s.v.unwrap_or([0.0; 2]);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let prob = 1.0 / params.modes as f64;
    let sigma = params.heading_std_deg.to_radians();
    Ok((0..params.modes)
        .map(|_| {
            let dtheta = sigma * standard_normal(&mut rng);
            let factor = (1.0 + params.speed_std * standard_normal(&mut rng)).max(0.0);
            let (sin, cos) = dtheta.sin_cos();
            let w = [
                factor * (cos * v[0] - sin * v[1]),
                factor * (sin * v[0] + cos * v[1]),
            ];
            let xy = extrapolate(history, s.last, horizon, |t| {
                [s.p[0] + w[0] * t, s.p[1] + w[1] * t]
            });
            Mode::new(prob, xy)
        })
        .collect())
}

/// The baselines by name, for drivers that run them over a dataset.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Baseline {
    /// [`constant_velocity`].
    ConstantVelocity,
    /// [`constant_acceleration`].
    ConstantAcceleration,
    /// [`ctrv`].
    Ctrv,
    /// [`multimodal_cv`].
    MultiModalCv(MultiModalCv),
}

impl Baseline {
    /// Short name: `cv`, `ca`, `ctrv`, `mmcv` (`cv-multi` is accepted by [`Baseline::parse`]).
    pub fn name(&self) -> &'static str {
        match self {
            Self::ConstantVelocity => "cv",
            Self::ConstantAcceleration => "ca",
            Self::Ctrv => "ctrv",
            Self::MultiModalCv(_) => "mmcv",
        }
    }

    /// Parses a short name ([`Baseline::name`]; `mmcv` with [`MultiModalCv::default`]).
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "cv" => Ok(Self::ConstantVelocity),
            "ca" => Ok(Self::ConstantAcceleration),
            "ctrv" => Ok(Self::Ctrv),
            "mmcv" | "cv-multi" => Ok(Self::MultiModalCv(MultiModalCv::default())),
            other => Err(EvalError::Config(format!(
                "unknown baseline {other:?} (cv, ca, ctrv, cv-multi / mmcv)"
            ))),
        }
    }

    /// The modes for `history` over `horizon` steps (`seed` matters for `mmcv` only).
    pub fn predict(&self, history: &History, horizon: usize, seed: u64) -> Result<Vec<Mode>> {
        match self {
            Self::ConstantVelocity => constant_velocity(history, horizon),
            Self::ConstantAcceleration => constant_acceleration(history, horizon),
            Self::Ctrv => ctrv(history, horizon),
            Self::MultiModalCv(p) => multimodal_cv(history, horizon, p, seed),
        }
    }
}
