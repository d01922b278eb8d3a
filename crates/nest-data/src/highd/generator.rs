//! A highway traffic generator that writes genuine highD-format recordings.
//!
//! [`generate`] simulates `N` recordings of a straight two-directional highway and writes each
//! as the three CSV files of the highD format ([`crate::highd::format`]), following its
//! conventions exactly: frames from 1 at 25 Hz, the image frame (x along the road, y down
//! across it), `x, y` the upper-left corner of the bounding box, drivingDirection 1 on the
//! upper lanes towards −x and 2 on the lower lanes towards +x, laneIds 2..=u and u+2..=u+l.
//!
//! # Road
//! `lanes` lanes of width `w` per direction. The upper markings are at
//! `y = y₀ + k w` (k = 0..=lanes), the lower ones start `median_width` below the last upper
//! marking. Lanes are counted from the right of the driving direction internally; the rightmost
//! lane of direction 1 is laneId 2 (top), that of direction 2 the bottom lane. Each direction is
//! simulated on `[−upstream_margin, section_length + downstream_margin]` along its driving
//! direction; a vehicle is *recorded* in every frame in which its whole box lies inside
//! `[0, section_length]`, so every track is one contiguous run of frames.
//!
//! # Longitudinal model: IDM
//! Every driver follows the Intelligent Driver Model (Treiber, Hennecke & Helbing, *Phys. Rev.
//! E* 62, 1805, 2000), see [`IdmParams`]:
//! `a = a_max [1 − (v/v0)^δ − (s*/s)²]`, `s* = s0 + max(0, vT + vΔv/(2√(a_max b)))`, with `s`
//! the net gap to the leader and `Δv = v − v_leader`; `δ = 4`. It is integrated with the
//! ballistic scheme ([`ballistic_update`]) at `dt = 0.04 s / substeps`, and every frame is
//! written at 25 Hz. The written `xAcceleration` is the acceleration applied from that frame.
//!
//! # Lane changes: MOBIL
//! Drivers not changing lane (and past a 2-6 s cool-down after the last change) evaluate MOBIL
//! (Kesting, Treiber & Helbing, *Transp. Res. Rec.* 1999, 86, 2007), see [`MobilParams`]:
//! safe if `ã_n ≥ −b_safe` (and `ã_c ≥ −b_safe`), wanted if
//! `ã_c − a_c + p (ã_n − a_n + ã_o − a_o) ± Δa_bias > Δa_th` (`+` to the right: keep right).
//! Decisions are taken one driver after another in a fixed order, each seeing the changes
//! decided before it. A change lasts `T_lc` (cars 3.5-6 s, trucks 5-8 s); the lateral position
//! follows the minimum-jerk quintic `σ(τ) = 10τ³ − 15τ⁴ + 6τ⁵`, `τ = t / T_lc`, between the two
//! lane centres, so `yVelocity` and `yAcceleration` are its exact derivatives and `laneId`
//! switches when the box centre crosses the marking. During the change the vehicle occupies
//! both lanes: it follows the leaders of both (the smaller IDM acceleration) and is the leader
//! of the followers in both, which keeps every lane free of overlaps.
//!
//! # Drivers and vehicles
//! Parameters are drawn per driver, uniformly:
//!
//! | | length (m) | width (m) | v0 (m/s) | T (s) | s0 (m) | a_max | b | p | Δa_th | Δa_bias |
//! |---|---|---|---|---|---|---|---|---|---|---|
//! | Car | 3.8-5.2 | 1.7-2.05 | `v̄_car` ± 15 % | 1.0-1.7 | 1.5-2.5 | 1.0-1.8 | 1.5-2.5 | 0-0.5 | 0.05-0.2 | 0.2-0.4 |
//! | Truck | 12-18 | 2.4-2.6 | `v̄_truck` ± 5 % | 1.5-2.2 | 2.5-3.5 | 0.4-0.8 | 1.0-1.5 | 0.3-0.7 | 0.2 | 0.5 |
//!
//! With a speed limit, car `v0` is 0.95-1.15 × the limit and truck `v0` at most the limit.
//! `b_safe` is 4 m/s² (cars), 3 m/s² (trucks). With 3 or more lanes trucks never use the
//! leftmost lane. Each driver keeps a constant lateral offset of at most 0.25 m in its lane.
//!
//! # Demand
//! The density ρ ([`GeneratorConfig::density`], vehicles per km and lane) sets both the initial
//! fill and the inflow. At the start of the warm-up every lane holds vehicles at front-to-front
//! spacings `(1/ρ) × U(0.6, 1.4)`, each at the equilibrium speed of its gap (at most its
//! leader's + 2 m/s). Vehicles then arrive at the upstream end of each direction as a Poisson
//! process of rate `lanes × ρ V_e(ρ)`, `V_e` the equilibrium speed of the mean driver (the mean
//! car desired speed with the class-mixed means of `T`, `s0`, `a_max`, `b`) at the net gap
//! `1/ρ − ℓ̄`, `ℓ̄` the class-mixed mean length ([`GeneratorConfig::equilibrium_speed`]). An
//! arrival draws its class (truck with probability `truck_share`) and a lane uniformly among
//! those its class may use, and queues there; the head of a queue enters (front at the upstream
//! end) at its `v0`, or else at `min(v0, v_last)`, the first whose IDM acceleration behind the
//! lane's last vehicle is at least −0.3 m/s², or waits for a later step.
//! Vehicles leave at the downstream end. Below the critical density (the maximum of
//! `ρ V_e(ρ)`) the road ends freely; above it the downstream traffic is a virtual leader per
//! lane at `V_e(ρ)` behind the last vehicle that left, a bottleneck that keeps the congested
//! state at density ρ (without one congestion would dissolve into free flow).
//! `V_e(ρ)` is that of the *mean* driver: in the heterogeneous simulated traffic slow drivers
//! (trucks above all) lead platoons, so speeds settle below it and the observed density
//! ([`RecordingSummary::mean_density`]) above ρ, by up to about a third near the critical
//! density (e.g. ρ = 15 /km: about 21 m/s against `V_e` = 28 m/s). Entering vehicles decide on
//! their first lane change 5-8 s after entry.
//!
//! # Output
//! `tracks.csv` rows are sorted by id, then frame. Neighbours are searched among the vehicles
//! recorded in the same frame, by `laneId`: preceding/following are the next vehicles ahead and
//! behind in the lane; on the left and right lanes (relative to the driving direction) a
//! vehicle is *alongside* when the boxes overlap along x (the one whose centre is closest),
//! else the nearest fully ahead / behind. `dhw` is the net distance from the front bumper to the
//! preceding vehicle's rear, `thw = dhw/|xVelocity|`, `ttc = dhw/(|v| − |v_preceding|)` when
//! closing in; all three 0 when undefined. `frontSightDistance` / `backSightDistance` are the
//! distances from the box centre to the section's downstream / upstream edge. In
//! `tracksMeta.csv` the velocities are speeds in the driving direction and `minDHW`, `minTHW`,
//! `minTTC` are `-1` when never defined. Positions, sizes and velocities have 2 decimals,
//! accelerations, `thw` and `ttc` 3.
//!
//! # Determinism
//! Recording `id` draws from `ChaCha8Rng::seed_from_u64(seed)` on stream `id`
//! (`set_stream`), and every step iterates vehicles in a fixed order, so the same configuration
//! and seed give byte-identical files; recordings are generated in parallel (rayon). The
//! measurement noise ([`PositionNoise`]) draws from its own stream, `2³² + id` of the same
//! seed, each track from its own offset in it, so a recording without noise is the same as
//! before and the noise does not change the traffic.

mod config;
mod idm;
mod mobil;
mod output;
mod sim;

use std::path::Path;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

pub use config::{FRAME_RATE, GeneratorConfig, PositionNoise};
pub use idm::{IdmParams, MIN_GAP, ballistic_update};
pub use mobil::{LaneChangeAccelerations, MobilParams, Side};
pub use output::{Class, RecordingSummary, Track, TrackMeta, TrackRow};

use crate::{DataError, Result};

/// One simulated recording held in memory: its tracks by ascending id and its summary.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// The summary [`write_recording`] would return for it.
    pub summary: RecordingSummary,
    /// The tracks, ids `1..=n` in order.
    pub tracks: Vec<Track>,
}

/// The random stream of recording `id` under `seed`.
fn recording_rng(seed: u64, id: u32) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(u64::from(id));
    rng
}

/// The measurement noise's random stream of track `track` of recording `id` under `seed`:
/// stream `2³² + id`, from word `track · 2⁴⁰` (a track draws far fewer words).
fn noise_rng(seed: u64, id: u32, track: u32) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream((1u64 << 32) + u64::from(id));
    rng.set_word_pos(u128::from(track) << 40);
    rng
}

/// Adds `noise` to the positions of `track` (see [`PositionNoise`]).
fn add_noise(track: &mut Track, noise: &PositionNoise, mut rng: ChaCha8Rng) {
    use rand_distr::{Distribution, StandardNormal};
    if noise.sigma_m == 0.0 {
        return;
    }
    let rho = if noise.correlation_s > 0.0 {
        (-1.0 / (FRAME_RATE * noise.correlation_s)).exp()
    } else {
        0.0
    };
    let innovation = (1.0 - rho * rho).sqrt() * noise.sigma_m;
    let mut draw = || -> f64 { StandardNormal.sample(&mut rng) };
    let (mut ex, mut ey) = (draw() * noise.sigma_m, draw() * noise.sigma_m);
    for (k, row) in track.rows.iter_mut().enumerate() {
        if k > 0 {
            ex = rho * ex + innovation * draw();
            ey = rho * ey + innovation * draw();
        }
        row.x += ex;
        row.y += ey;
    }
}

/// Runs recording `id`, passing each track, with the configuration's measurement noise, to
/// `sink` as the simulation emits it.
fn run_recording(
    config: &GeneratorConfig,
    id: u32,
    seed: u64,
    sink: &mut dyn FnMut(Track) -> Result<()>,
) -> Result<()> {
    let noise = config.position_noise;
    sim::Simulation::new(config, recording_rng(seed, id)).run(&mut |mut track| {
        if let Some(n) = &noise {
            let rng = noise_rng(seed, id, track.id);
            add_noise(&mut track, n, rng);
        }
        sink(track)
    })
}

/// Simulates recording `id` of `config` under `seed` without writing it.
pub fn simulate(config: &GeneratorConfig, id: u32, seed: u64) -> Result<Recording> {
    config.validate()?;
    let mut tracks = Vec::new();
    run_recording(config, id, seed, &mut |track| {
        tracks.push(track);
        Ok(())
    })?;
    tracks.sort_by_key(|t| t.id);
    let mut totals = output::Totals::default();
    for track in &tracks {
        totals.add(track);
    }
    Ok(Recording {
        summary: totals.summary(config, id),
        tracks,
    })
}

/// Simulates recording `id` of `config` under `seed` and writes its three files into `dir`
/// (which must exist), streaming `tracks.csv`.
pub fn write_recording(
    config: &GeneratorConfig,
    dir: &Path,
    id: u32,
    seed: u64,
) -> Result<RecordingSummary> {
    config.validate()?;
    let mut writer = output::RecordingWriter::create(dir, id)?;
    run_recording(config, id, seed, &mut |track| writer.push(track))?;
    writer.finish(config)
}

/// Generates recordings `1..=recordings` of `config` into `out_dir` (created if missing), each
/// from its own stream of `seed`, and returns their summaries in id order.
pub fn generate(
    config: &GeneratorConfig,
    out_dir: &Path,
    recordings: u32,
    seed: u64,
) -> Result<Vec<RecordingSummary>> {
    config.validate()?;
    if recordings == 0 {
        return Err(DataError::InvalidConfig {
            what: "generator",
            field: "recordings",
            reason: "at least one recording is needed".into(),
        });
    }
    std::fs::create_dir_all(out_dir).map_err(|source| DataError::Io {
        path: out_dir.to_path_buf(),
        source,
    })?;
    (1..=recordings)
        .into_par_iter()
        .map(|id| write_recording(config, out_dir, id, seed))
        .collect()
}
