//! Agent-centric samples: one target agent, its observed history and its future, the
//! surrounding agents and the nearby lanes, all in the target-centric [`Frame2`].
//!
//! # Shapes
//! - `agents[a].features`: `[T_h, F]` with `F = 8`:
//!   `[x, y, vx, vy, ax, ay, sin heading, cos heading]` (see the `FEAT_*` constants);
//!   `agents[0]` is the target;
//! - `agents[a].mask`: `[T_h]`, `true` where the agent is annotated at that step;
//! - `future`: `[T_f, 2]` target positions with `future_mask: [T_f]`;
//! - `lanes[l].points`: `[P, 2]` centreline points, resampled evenly along the part of the lane
//!   inside the spec's lane extent (the perception range when it has none).
//!
//! # Kinematics
//! Recorded velocities and accelerations (highD) are rotated into the local frame. Where the
//! dataset lacks them they are finite differences over the *sampled* steps, with the real time
//! between the steps' frames: backward difference where the previous step is annotated, forward
//! difference where only the next one is, 0 for an isolated step. Headings are the recorded ones
//! or the direction of the velocity when the speed exceeds [`HEADING_MIN_SPEED`], carried over
//! from the nearest step that had one otherwise. Nothing is interpolated across a gap: a step
//! without an annotation stays masked.
//!
//! With [`Kinematics::Differenced`] the recorded columns are not read and every velocity and
//! acceleration is those finite differences. With [`Kinematics::Smoothed`] the recorded
//! columns are not read either: at each annotated step
//! (frame `f`) the track's positions at its native frames in `[f − W, f]` (`W` the window in
//! frames) are fit by least squares with `p(t) = c₀ + c₁ t + c₂ t²`, `t` in seconds from `f`
//! (so `t ≤ 0`), and the features are `v = c₁`, `a = 2 c₂` at `t = 0`; a step with fewer than
//! three positions in its window (or a degenerate fit) takes the finite differences above.
//!
//! # Target heading
//! The local x axis is the target's heading at the current step: the recorded heading if there
//! is one, else the direction of its current velocity, else (a standing agent) the direction of
//! its displacement over the observed steps when that exceeds 0.1 m, else world +x.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::error::{DataError, Result};
use crate::frame::Frame2;
use crate::scene::Scene;
use crate::spec::{Kinematics, SampleSpec};
use crate::split::Split;
use crate::track::{AgentClass, Track};

/// Number of per-step agent features.
pub const AGENT_FEATURES: usize = 8;
/// Feature index of x.
pub const FEAT_X: usize = 0;
/// Feature index of y.
pub const FEAT_Y: usize = 1;
/// Feature index of the x velocity.
pub const FEAT_VX: usize = 2;
/// Feature index of the y velocity.
pub const FEAT_VY: usize = 3;
/// Feature index of the x acceleration.
pub const FEAT_AX: usize = 4;
/// Feature index of the y acceleration.
pub const FEAT_AY: usize = 5;
/// Feature index of sin(heading).
pub const FEAT_SIN: usize = 6;
/// Feature index of cos(heading).
pub const FEAT_COS: usize = 7;
/// Below this speed (m/s) a velocity does not define a heading.
pub const HEADING_MIN_SPEED: f64 = 0.2;

/// One agent's observed steps in the target frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentHistory {
    /// The dataset's agent id.
    pub id: String,
    /// The agent's class.
    pub class: AgentClass,
    /// `[T_h, F]` features (zeros where masked).
    pub features: Vec<[f32; AGENT_FEATURES]>,
    /// `[T_h]` annotation mask.
    pub mask: Vec<bool>,
}

/// One lane near the target, in the target frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LaneSample {
    /// The map's lane id.
    pub id: String,
    /// `[P, 2]` centreline points.
    pub points: Vec<[f32; 2]>,
}

/// One training or evaluation sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    /// Unique id: `<scene id>/<current frame>/<target id>`.
    pub id: String,
    /// Dataset name.
    pub dataset: String,
    /// Scene / recording id.
    pub scene_id: String,
    /// Source file.
    pub file: String,
    /// Split of the scene.
    pub split: Split,
    /// The current (last observed) frame.
    pub frame: i64,
    /// Nominal seconds between steps (`1 / rate_hz`).
    pub dt: f64,
    /// The frames of the `T_h + T_f` steps.
    pub frames: Vec<i64>,
    /// Target frame ↔ world.
    pub transform: Frame2,
    /// `agents[0]` is the target; then surrounding agents by increasing distance.
    pub agents: Vec<AgentHistory>,
    /// `[T_f, 2]` target future in the target frame.
    pub future: Vec<[f32; 2]>,
    /// `[T_f]` future validity.
    pub future_mask: Vec<bool>,
    /// Nearby lanes by increasing distance.
    pub lanes: Vec<LaneSample>,
    /// Surrounding agents in range that did not fit in `max_agents`.
    pub dropped_agents: usize,
    /// Lanes in range that did not fit in `max_lanes`.
    pub dropped_lanes: usize,
}

impl Sample {
    /// Removes every agent but the target, counting the removed ones in `dropped_agents`: the
    /// "no neighbours" counterfactual (`cargo xtask eval --target-only`) and baseline
    /// (`cargo xtask train --target-only`).
    pub fn keep_target_only(&mut self) {
        self.dropped_agents += self.agents.len().saturating_sub(1);
        self.agents.truncate(1);
    }

    /// The target's history.
    pub fn target(&self) -> &AgentHistory {
        &self.agents[0]
    }

    /// The target's future in world coordinates, `None` at masked steps.
    pub fn future_world(&self) -> Vec<Option<[f64; 2]>> {
        self.future
            .iter()
            .zip(&self.future_mask)
            .map(|(p, &m)| m.then(|| self.transform.to_world([f64::from(p[0]), f64::from(p[1])])))
            .collect()
    }

    /// The same sample seen in a local frame rotated by `angle` radians (counter-clockwise):
    /// every position, velocity, acceleration, heading, future point and lane point `p`
    /// becomes `R(angle) p`, and the transform's heading becomes `θ − angle`, so that world
    /// coordinates ([`Sample::future_world`], [`Sample::history_world`]) are unchanged. This is
    /// the rotation augmentation of the training loop (masked, zero entries stay zero).
    ///
    /// # Shapes
    /// Unchanged: agents `[N, T_h, 8]`, future `[T_f, 2]`, lanes `[L, P, 2]`.
    pub fn rotated(&self, angle: f64) -> Sample {
        let (s, c) = angle.sin_cos();
        let rot = |x: f32, y: f32| -> (f32, f32) {
            let (x, y) = (f64::from(x), f64::from(y));
            ((c * x - s * y) as f32, (s * x + c * y) as f32)
        };
        let mut out = self.clone();
        for agent in &mut out.agents {
            for f in &mut agent.features {
                for (i, j) in [
                    (FEAT_X, FEAT_Y),
                    (FEAT_VX, FEAT_VY),
                    (FEAT_AX, FEAT_AY),
                    (FEAT_COS, FEAT_SIN),
                ] {
                    let (a, b) = rot(f[i], f[j]);
                    f[i] = a;
                    f[j] = b;
                }
            }
        }
        for p in &mut out.future {
            let (a, b) = rot(p[0], p[1]);
            *p = [a, b];
        }
        for lane in &mut out.lanes {
            for p in &mut lane.points {
                let (a, b) = rot(p[0], p[1]);
                *p = [a, b];
            }
        }
        out.transform = Frame2::new(self.transform.origin, self.transform.heading - angle);
        out
    }

    /// The target's observed positions in world coordinates, `None` at masked steps.
    pub fn history_world(&self) -> Vec<Option<[f64; 2]>> {
        let t = self.target();
        t.features
            .iter()
            .zip(&t.mask)
            .map(|(f, &m)| {
                m.then(|| {
                    self.transform
                        .to_world([f64::from(f[FEAT_X]), f64::from(f[FEAT_Y])])
                })
            })
            .collect()
    }
}

/// The ids of `b`'s samples that also occur in `a` (in `b`'s order): empty for splits that do
/// not leak. Two splits of one dataset must never share a sample (`<scene>/<frame>/<target>`).
///
/// # Shapes
/// `a [N_a]`, `b [N_b]` samples → at most `N_b` ids; `O(N_a + N_b)`.
pub fn shared_samples<'b>(a: &[Sample], b: &'b [Sample]) -> Vec<&'b str> {
    let ids: std::collections::HashSet<&str> = a.iter().map(|s| s.id.as_str()).collect();
    b.iter()
        .map(|s| s.id.as_str())
        .filter(|id| ids.contains(id))
        .collect()
}

/// A scene with a frame → annotations index, for building many samples from it.
#[derive(Debug, Clone)]
pub struct SceneIndex {
    /// The scene.
    pub scene: Scene,
    by_frame: BTreeMap<i64, Vec<(usize, usize)>>,
}

impl SceneIndex {
    /// Indexes every annotation of the scene by frame. `O(rows log rows)`.
    pub fn new(scene: Scene) -> Self {
        let mut by_frame: BTreeMap<i64, Vec<(usize, usize)>> = BTreeMap::new();
        for (ti, track) in scene.tracks.iter().enumerate() {
            for (row, &f) in track.frames.iter().enumerate() {
                by_frame.entry(f).or_default().push((ti, row));
            }
        }
        SceneIndex { scene, by_frame }
    }

    /// `(track index, row)` of every annotation at `frame`.
    pub fn at(&self, frame: i64) -> &[(usize, usize)] {
        self.by_frame.get(&frame).map_or(&[], Vec::as_slice)
    }

    /// The distinct annotated frames, increasing.
    pub fn frames(&self) -> impl Iterator<Item = i64> + '_ {
        self.by_frame.keys().copied()
    }

    /// Builds the sample of track `target` over `frames` (`T_h + T_f` frames, the current one
    /// at index `T_h − 1`).
    ///
    /// # Errors
    /// [`DataError::Sample`] naming the scene's file and the sample when `frames` does not
    /// have `T_h + T_f` entries, the target index is out of range, or the target is not
    /// annotated at the current frame.
    pub fn build(&self, target: usize, frames: &[i64], spec: &SampleSpec) -> Result<Sample> {
        let (th, tf) = (spec.history, spec.future);
        let scene = &self.scene;
        let window_err = |sample: String, message: String| DataError::Sample {
            file: scene.meta.file.clone(),
            sample,
            message,
        };
        let scene_sample = |what: &str| format!("{}/?/{what}", scene.meta.scene_id);
        if frames.len() != th + tf || th == 0 {
            return Err(window_err(
                scene_sample(&format!("track {target}")),
                format!(
                    "{} frames for {th} history + {tf} future steps",
                    frames.len()
                ),
            ));
        }
        let track = scene.tracks.get(target).ok_or_else(|| {
            window_err(
                scene_sample(&format!("track {target}")),
                format!("target track {target} out of range"),
            )
        })?;
        let current = frames[th - 1];
        let cur_row = track.index_of(current).ok_or_else(|| {
            window_err(
                format!("{}/{current}/{}", scene.meta.scene_id, track.id),
                format!("target {} is not annotated at frame {current}", track.id),
            )
        })?;
        let rate = scene.meta.frame_rate;
        let hist_frames = &frames[..th];

        let target_steps = steps_of(track, hist_frames);
        let how = spec.kinematics;
        // The target's kinematics, computed once for its heading and its features.
        let target_kin = kinematics(track, &target_steps, hist_frames, rate, how);
        let heading = target_heading(track, cur_row, &target_steps, &target_kin.0);
        let transform = Frame2::new([track.x[cur_row], track.y[cur_row]], heading);
        let origin = transform.origin;

        // Candidate neighbours: annotated at some observed step; distance at their last one.
        let mut latest: BTreeMap<usize, usize> = BTreeMap::new();
        for &f in hist_frames {
            for &(ti, row) in self.at(f) {
                if ti != target {
                    latest.insert(ti, row);
                }
            }
        }
        let mut candidates: Vec<(f64, usize)> = latest
            .into_iter()
            .filter_map(|(ti, row)| {
                let t = &scene.tracks[ti];
                let d = (t.x[row] - origin[0]).hypot(t.y[row] - origin[1]);
                (d <= spec.range_m).then_some((d, ti))
            })
            .collect();
        candidates.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let keep = spec.max_agents.saturating_sub(1);
        let dropped_agents = candidates.len().saturating_sub(keep);
        candidates.truncate(keep);

        let mut agents = Vec::with_capacity(candidates.len() + 1);
        agents.push(history_of(track, &target_steps, target_kin, &transform));
        for &(_, ti) in &candidates {
            let t = &scene.tracks[ti];
            let steps = steps_of(t, hist_frames);
            let kin = kinematics(t, &steps, hist_frames, rate, how);
            agents.push(history_of(t, &steps, kin, &transform));
        }

        let mut future = Vec::with_capacity(tf);
        let mut future_mask = Vec::with_capacity(tf);
        for &f in &frames[th..] {
            match track.index_of(f) {
                Some(r) => {
                    let p = transform.to_local([track.x[r], track.y[r]]);
                    future.push([p[0] as f32, p[1] as f32]);
                    future_mask.push(true);
                }
                None => {
                    future.push([0.0, 0.0]);
                    future_mask.push(false);
                }
            }
        }

        let (lanes, dropped_lanes) = nearby_lanes(scene, &transform, spec);
        Ok(Sample {
            id: format!("{}/{}/{}", scene.meta.scene_id, current, track.id),
            dataset: scene.meta.dataset.clone(),
            scene_id: scene.meta.scene_id.clone(),
            file: scene.meta.file.clone(),
            split: scene.meta.split,
            frame: current,
            dt: spec.dt(),
            frames: frames.to_vec(),
            transform,
            agents,
            future,
            future_mask,
            lanes,
            dropped_agents,
            dropped_lanes,
        })
    }
}

/// Row of `track` at each frame, `None` where not annotated.
fn steps_of(track: &Track, frames: &[i64]) -> Vec<Option<usize>> {
    frames.iter().map(|&f| track.index_of(f)).collect()
}

/// Seconds between two frames.
fn seconds(a: i64, b: i64, rate: f64) -> f64 {
    (b - a) as f64 / rate
}

/// Finite differences of `values` over the sampled steps (see the module docs): backward
/// where the previous step has a value, forward where only the next one has, 0 for an
/// isolated step; `None` where the step itself has no value.
fn finite_differences(
    values: &[Option<[f64; 2]>],
    frames: &[i64],
    rate: f64,
) -> Vec<Option<[f64; 2]>> {
    let diff = |a: [f64; 2], b: [f64; 2], dt: f64| [(b[0] - a[0]) / dt, (b[1] - a[1]) / dt];
    (0..values.len())
        .map(|k| {
            let here = values[k]?;
            if let Some(prev) = k.checked_sub(1).and_then(|j| values[j]) {
                return Some(diff(prev, here, seconds(frames[k - 1], frames[k], rate)));
            }
            if let Some(next) = values.get(k + 1).copied().flatten() {
                return Some(diff(here, next, seconds(frames[k], frames[k + 1], rate)));
            }
            Some([0.0, 0.0])
        })
        .collect()
}

/// The recorded pair `(a, b)` at each annotated step, when the track has both columns.
fn recorded(
    a: &Option<Vec<f64>>,
    b: &Option<Vec<f64>>,
    steps: &[Option<usize>],
) -> Option<Vec<Option<[f64; 2]>>> {
    let (a, b) = (a.as_ref()?, b.as_ref()?);
    Some(steps.iter().map(|s| s.map(|r| [a[r], b[r]])).collect())
}

/// A world 2-vector per sampled step, `None` where the step is not annotated.
type Steps2 = Vec<Option<[f64; 2]>>;

/// World velocities and accelerations at the sampled steps (see the module docs,
/// "Kinematics"): recorded, or finite differences of the positions and of those velocities;
/// with [`Kinematics::Smoothed`] the causal quadratic fit where it has three positions.
fn kinematics(
    track: &Track,
    steps: &[Option<usize>],
    frames: &[i64],
    rate: f64,
    how: Kinematics,
) -> (Steps2, Steps2) {
    let from_positions = || {
        let pos: Vec<Option<[f64; 2]>> = steps
            .iter()
            .map(|s| s.map(|r| [track.x[r], track.y[r]]))
            .collect();
        finite_differences(&pos, frames, rate)
    };
    match how {
        Kinematics::Recorded => {
            let vel = recorded(&track.vx, &track.vy, steps).unwrap_or_else(from_positions);
            let acc = recorded(&track.ax, &track.ay, steps)
                .unwrap_or_else(|| finite_differences(&vel, frames, rate));
            (vel, acc)
        }
        Kinematics::Differenced => {
            let vel = from_positions();
            let acc = finite_differences(&vel, frames, rate);
            (vel, acc)
        }
        Kinematics::Smoothed { window_s } => {
            let vel_fd = from_positions();
            let acc_fd = finite_differences(&vel_fd, frames, rate);
            let window = (window_s * rate).round().max(0.0) as i64;
            let fits: Vec<Option<[[f64; 2]; 2]>> = steps
                .iter()
                .map(|s| s.and_then(|r| quadratic_fit_at(track, r, window, rate)))
                .collect();
            let vel = (0..steps.len())
                .map(|k| fits[k].map(|f| f[0]).or(vel_fd[k]))
                .collect();
            let acc = (0..steps.len())
                .map(|k| fits[k].map(|f| f[1]).or(acc_fd[k]))
                .collect();
            (vel, acc)
        }
    }
}

/// The causal least-squares quadratic through `track`'s positions at the rows whose frame lies
/// in `[frames[row] − window, frames[row]]`: `[v, a]` (world, per second) at `frames[row]`, or
/// `None` with fewer than three positions or a degenerate system.
fn quadratic_fit_at(track: &Track, row: usize, window: i64, rate: f64) -> Option<[[f64; 2]; 2]> {
    let end = *track.frames.get(row)?;
    // Normal equations of [1, t, t²] (t ≤ 0, seconds), summed over the window's rows.
    let (mut m, mut bx, mut by, mut n) = ([[0.0f64; 3]; 3], [0.0f64; 3], [0.0f64; 3], 0usize);
    for j in (0..=row).rev() {
        let f = track.frames[j];
        if f < end - window {
            break;
        }
        let t = (f - end) as f64 / rate;
        let basis = [1.0, t, t * t];
        for a in 0..3 {
            for b in 0..3 {
                m[a][b] += basis[a] * basis[b];
            }
            bx[a] += basis[a] * track.x[j];
            by[a] += basis[a] * track.y[j];
        }
        n += 1;
    }
    if n < 3 {
        return None;
    }
    let cx = solve3(m, bx)?;
    let cy = solve3(m, by)?;
    Some([[cx[1], cy[1]], [2.0 * cx[2], 2.0 * cy[2]]])
}

/// `m c = b` for a symmetric positive semi-definite 3 × 3 `m` by Cramer's rule; `None` when
/// `m` is (nearly) singular relative to its scale.
fn solve3(m: [[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let det = |a: [[f64; 3]; 3]| {
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
            - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    };
    let d = det(m);
    let scale = m[0][0] * m[1][1] * m[2][2];
    if !(d.is_finite() && scale > 0.0 && d.abs() > 1e-12 * scale) {
        return None;
    }
    let mut c = [0.0; 3];
    for (i, ci) in c.iter_mut().enumerate() {
        let mut a = m;
        for r in 0..3 {
            a[r][i] = b[r];
        }
        *ci = det(a) / d;
    }
    Some(c)
}

/// World headings: recorded, else from the velocity, else carried from the nearest step.
fn headings(track: &Track, steps: &[Option<usize>], vel: &[Option<[f64; 2]>]) -> Vec<Option<f64>> {
    let own: Vec<Option<f64>> = (0..steps.len())
        .map(|k| {
            let r = steps[k]?;
            if let Some(h) = &track.heading {
                return Some(h[r]);
            }
            let v = vel[k]?;
            (v[0].hypot(v[1]) > HEADING_MIN_SPEED).then(|| v[1].atan2(v[0]))
        })
        .collect();
    (0..steps.len())
        .map(|k| {
            steps[k]?;
            if own[k].is_some() {
                return own[k];
            }
            // Nearest step (earlier first on ties) with a heading.
            (1..steps.len())
                .flat_map(|d| [k.checked_sub(d), Some(k + d)])
                .flatten()
                .filter(|&j| j < steps.len())
                .find_map(|j| own[j])
        })
        .collect()
}

/// The target's heading at `cur_row` from its recorded heading, else its velocities at the
/// sampled steps `vel`, else its displacement (see the module docs).
fn target_heading(
    track: &Track,
    cur_row: usize,
    steps: &[Option<usize>],
    vel: &[Option<[f64; 2]>],
) -> f64 {
    if let Some(h) = &track.heading {
        return h[cur_row];
    }
    if let Some(Some(v)) = vel.last() {
        if v[0].hypot(v[1]) > HEADING_MIN_SPEED {
            return v[1].atan2(v[0]);
        }
    }
    let first = steps.iter().flatten().next().copied().unwrap_or(cur_row);
    let (dx, dy) = (
        track.x[cur_row] - track.x[first],
        track.y[cur_row] - track.y[first],
    );
    if dx.hypot(dy) > 0.1 {
        dy.atan2(dx)
    } else {
        0.0
    }
}

/// The history of `track` at its sampled `steps` in the frame `tf`, with its world velocities
/// and accelerations `(vel, acc)` there (from [`kinematics`]).
fn history_of(
    track: &Track,
    steps: &[Option<usize>],
    (vel, acc): (Steps2, Steps2),
    tf: &Frame2,
) -> AgentHistory {
    let head = headings(track, steps, &vel);
    let mut features = Vec::with_capacity(steps.len());
    let mut mask = Vec::with_capacity(steps.len());
    for k in 0..steps.len() {
        match steps[k] {
            Some(r) => {
                let p = tf.to_local([track.x[r], track.y[r]]);
                let v = tf.vec_to_local(vel[k].unwrap_or([0.0, 0.0]));
                let a = tf.vec_to_local(acc[k].unwrap_or([0.0, 0.0]));
                let h = head[k].map_or(0.0, |h| h - tf.heading);
                features.push([
                    p[0] as f32,
                    p[1] as f32,
                    v[0] as f32,
                    v[1] as f32,
                    a[0] as f32,
                    a[1] as f32,
                    h.sin() as f32,
                    h.cos() as f32,
                ]);
                mask.push(true);
            }
            None => {
                features.push([0.0; AGENT_FEATURES]);
                mask.push(false);
            }
        }
    }
    AgentHistory {
        id: track.id.clone(),
        class: track.class,
        features,
        mask,
    }
}

/// Lanes with centreline points inside the spec's lane extent (the `range_m` disc without one),
/// clipped to their longest run of consecutive points inside it, resampled to `P` points.
fn nearby_lanes(scene: &Scene, tf: &Frame2, spec: &SampleSpec) -> (Vec<LaneSample>, usize) {
    if spec.max_lanes == 0 {
        return (Vec::new(), 0);
    }
    let mut found: Vec<(f64, LaneSample)> = Vec::new();
    for lane in &scene.lanes {
        let local: Vec<[f64; 2]> = lane.centreline.iter().map(|&p| tf.to_local(p)).collect();
        // The longest run of consecutive points inside the extent (or the range).
        let inside = |p: &[f64; 2]| match spec.lane_extent {
            Some([x0, x1, y0, y1]) => (x0..=x1).contains(&p[0]) && (y0..=y1).contains(&p[1]),
            None => p[0].hypot(p[1]) <= spec.range_m,
        };
        let mut best: &[[f64; 2]] = &[];
        let mut start = None;
        for (i, p) in local.iter().enumerate() {
            match (inside(p), start) {
                (true, None) => start = Some(i),
                (false, Some(s)) => {
                    if i - s > best.len() {
                        best = &local[s..i];
                    }
                    start = None;
                }
                _ => {}
            }
        }
        if let Some(s) = start {
            if local.len() - s > best.len() {
                best = &local[s..];
            }
        }
        if best.len() < 2 {
            continue;
        }
        let d = best
            .iter()
            .map(|p| p[0].hypot(p[1]))
            .fold(f64::INFINITY, f64::min);
        found.push((
            d,
            LaneSample {
                id: lane.id.clone(),
                points: resample(best, spec.lane_points),
            },
        ));
    }
    found.sort_by(|a, b| a.0.total_cmp(&b.0).then_with(|| a.1.id.cmp(&b.1.id)));
    let dropped = found.len().saturating_sub(spec.max_lanes);
    found.truncate(spec.max_lanes);
    (found.into_iter().map(|(_, l)| l).collect(), dropped)
}

/// `n` points evenly spaced by arc length along a polyline of at least 2 points.
pub fn resample(poly: &[[f64; 2]], n: usize) -> Vec<[f32; 2]> {
    let mut cum = vec![0.0];
    for w in poly.windows(2) {
        let last = cum[cum.len() - 1];
        cum.push(last + (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]));
    }
    let total = cum[cum.len() - 1];
    let mut seg = 0;
    (0..n)
        .map(|i| {
            let s = if n == 1 {
                0.0
            } else {
                total * i as f64 / (n - 1) as f64
            };
            while seg + 2 < cum.len() && cum[seg + 1] < s {
                seg += 1;
            }
            let len = cum[seg + 1] - cum[seg];
            let u = if len > 0.0 {
                ((s - cum[seg]) / len).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let (a, b) = (poly[seg], poly[seg + 1]);
            [
                (a[0] + u * (b[0] - a[0])) as f32,
                (a[1] + u * (b[1] - a[1])) as f32,
            ]
        })
        .collect()
}
