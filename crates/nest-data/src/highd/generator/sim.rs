//! The microscopic simulation behind the generator: IDM drivers on `2 × lanes` lanes, MOBIL
//! lane changes with a quintic lateral profile, Poisson inflow and the highD observation of the
//! recorded section (see the parent module for the model).

use std::collections::VecDeque;

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::config::{FRAME_RATE, GeneratorConfig};
use super::idm::{IdmParams, ballistic_update};
use super::mobil::{LaneChangeAccelerations, MobilParams, Side};
use super::output::{Class, Track, TrackRow};
use crate::Result;

/// The largest IDM deceleration (m/s²) an entering vehicle may start with.
const ENTRY_DECELERATION: f64 = 0.3;

#[derive(Debug, Clone, Copy)]
struct Driver {
    idm: IdmParams,
    mobil: MobilParams,
    class: Class,
    length: f64,
    width: f64,
    lane_change_duration: f64,
    lateral_offset: f64,
}

#[derive(Debug, Clone, Copy)]
struct LaneChange {
    target: usize,
    start: f64,
    duration: f64,
}

#[derive(Debug)]
struct Vehicle {
    driver: Driver,
    /// 0: upper carriageway (drivingDirection 1), 1: lower (drivingDirection 2).
    dir: usize,
    /// Front bumper along the driving direction (m), 0 at the section's upstream edge.
    s: f64,
    v: f64,
    acc: f64,
    /// Lane counted from the right in the driving direction, 0..lanes.
    lane: usize,
    change: Option<LaneChange>,
    next_decision: f64,
    track: Option<Track>,
}

impl Vehicle {
    fn rear(&self) -> f64 {
        self.s - self.driver.length
    }
}

/// The downstream traffic of a lane in the congested regime: a virtual leader at `V_e(ρ)`.
#[derive(Debug, Clone, Copy)]
struct Ghost {
    rear: f64,
}

#[derive(Debug, Clone, Copy)]
enum Leader {
    Vehicle(usize),
    Ghost(Ghost),
    Free,
}

/// Where a vehicle would sit in a lane list: its leader and follower there.
struct Slot {
    leader: Option<usize>,
    follower: Option<usize>,
    index: usize,
}

fn quintic(tau: f64) -> (f64, f64, f64) {
    let t = tau.clamp(0.0, 1.0);
    let (t2, t3) = (t * t, t * t * t);
    (
        10.0 * t3 - 15.0 * t3 * t + 6.0 * t3 * t2,
        30.0 * t2 - 60.0 * t3 + 30.0 * t2 * t2,
        60.0 * t - 180.0 * t2 + 120.0 * t3,
    )
}

fn uniform(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

/// The simulation of one recording.
pub(crate) struct Simulation<'a> {
    cfg: &'a GeneratorConfig,
    rng: ChaCha8Rng,
    n: usize,
    dt: f64,
    t: f64,
    s_min: f64,
    s_max: f64,
    vehicles: Vec<Vehicle>,
    lists: Vec<Vec<usize>>,
    ghosts: Vec<Option<Ghost>>,
    queues: Vec<VecDeque<Driver>>,
    next_arrival: [f64; 2],
    arrival_rate: f64,
    downstream_speed: Option<f64>,
    upper: Vec<f64>,
    lower: Vec<f64>,
    next_track_id: u32,
    acc_buf: Vec<f64>,
    visible: Vec<usize>,
    buckets: Vec<Vec<usize>>,
}

impl<'a> Simulation<'a> {
    /// A simulation of `cfg` (already validated) drawing from `rng`, with the road filled.
    pub(crate) fn new(cfg: &'a GeneratorConfig, rng: ChaCha8Rng) -> Self {
        let n = cfg.lanes;
        let congested = cfg.density > cfg.critical_density();
        let mut sim = Self {
            cfg,
            rng,
            n,
            dt: 1.0 / (FRAME_RATE * f64::from(cfg.substeps)),
            t: -cfg.warmup,
            s_min: -cfg.upstream_margin,
            s_max: cfg.section_length + cfg.downstream_margin,
            vehicles: Vec::new(),
            lists: vec![Vec::new(); 2 * n],
            ghosts: vec![None; 2 * n],
            queues: vec![VecDeque::new(); 2 * n],
            next_arrival: [0.0; 2],
            arrival_rate: n as f64 * cfg.inflow_per_lane(),
            downstream_speed: congested.then(|| cfg.equilibrium_speed()),
            upper: cfg.upper_lane_markings(),
            lower: cfg.lower_lane_markings(),
            next_track_id: 1,
            acc_buf: Vec::new(),
            visible: Vec::new(),
            buckets: vec![Vec::new(); 2 * n + 4],
        };
        for dir in 0..2 {
            sim.next_arrival[dir] = sim.t + sim.exponential();
        }
        sim.fill();
        sim
    }

    fn exponential(&mut self) -> f64 {
        let u: f64 = self.rng.random();
        -(1.0 - u).ln() / self.arrival_rate
    }

    fn allowed(&self, class: Class, lane: usize) -> bool {
        class == Class::Car || self.n < 3 || lane + 1 < self.n
    }

    fn sample_driver(&mut self, class: Class) -> Driver {
        let cfg = self.cfg;
        let rng = &mut self.rng;
        let (idm, mobil, length, width, lane_change_duration) = match class {
            Class::Car => {
                let v0 = match cfg.speed_limit {
                    Some(limit) => limit * uniform(rng, 0.95, 1.15),
                    None => cfg.car_desired_speed * uniform(rng, 0.85, 1.15),
                };
                let idm = IdmParams {
                    v0,
                    time_headway: uniform(rng, 1.0, 1.7),
                    s0: uniform(rng, 1.5, 2.5),
                    a_max: uniform(rng, 1.0, 1.8),
                    b_comf: uniform(rng, 1.5, 2.5),
                    delta: 4.0,
                };
                let mobil = MobilParams {
                    politeness: uniform(rng, 0.0, 0.5),
                    threshold: uniform(rng, 0.05, 0.2),
                    bias_right: uniform(rng, 0.2, 0.4),
                    b_safe: 4.0,
                };
                (
                    idm,
                    mobil,
                    uniform(rng, 3.8, 5.2),
                    uniform(rng, 1.7, 2.05),
                    uniform(rng, 3.5, 6.0),
                )
            }
            Class::Truck => {
                let mut v0 = cfg.truck_desired_speed * uniform(rng, 0.95, 1.05);
                if let Some(limit) = cfg.speed_limit {
                    v0 = v0.min(limit);
                }
                let idm = IdmParams {
                    v0,
                    time_headway: uniform(rng, 1.5, 2.2),
                    s0: uniform(rng, 2.5, 3.5),
                    a_max: uniform(rng, 0.4, 0.8),
                    b_comf: uniform(rng, 1.0, 1.5),
                    delta: 4.0,
                };
                let mobil = MobilParams {
                    politeness: uniform(rng, 0.3, 0.7),
                    threshold: 0.2,
                    bias_right: 0.5,
                    b_safe: 3.0,
                };
                (
                    idm,
                    mobil,
                    uniform(rng, 12.0, 18.0),
                    uniform(rng, 2.4, 2.6),
                    uniform(rng, 5.0, 8.0),
                )
            }
        };
        let room = ((cfg.lane_width - width) / 2.0 - 0.1).clamp(0.0, 0.25);
        let lateral_offset = uniform(rng, -room, room);
        Driver {
            idm,
            mobil,
            class,
            length,
            width,
            lane_change_duration,
            lateral_offset,
        }
    }

    fn sample_class(&mut self) -> Class {
        if self.rng.random::<f64>() < self.cfg.truck_share {
            Class::Truck
        } else {
            Class::Car
        }
    }

    /// Fills every lane of the simulated road with the target density, each vehicle at the
    /// equilibrium speed of its gap (at most 2 m/s faster than its leader).
    fn fill(&mut self) {
        let spacing = 1000.0 / self.cfg.density;
        for dir in 0..2 {
            for lane in 0..self.n {
                let key = dir * self.n + lane;
                let mut leader: Option<(f64, f64)> = None; // (rear, speed)
                if let Some(v) = self.downstream_speed {
                    let rear = self.s_max + spacing;
                    self.ghosts[key] = Some(Ghost { rear });
                    leader = Some((rear, v));
                }
                let mut front = self.s_max - spacing * self.rng.random::<f64>();
                loop {
                    let mut class = self.sample_class();
                    if !self.allowed(class, lane) {
                        class = Class::Car;
                    }
                    let driver = self.sample_driver(class);
                    if let Some((rear, _)) = leader {
                        front = front.min(rear - (driver.idm.s0 + 1.0));
                    }
                    if front - driver.length < self.s_min {
                        break;
                    }
                    let (gap, cap) = match leader {
                        Some((rear, v)) => (rear - front, v + 2.0),
                        None => (spacing - driver.length, f64::INFINITY),
                    };
                    let v = driver.idm.equilibrium_speed(gap).min(cap);
                    let next_decision = self.t + uniform(&mut self.rng, 0.0, 2.0);
                    self.vehicles.push(Vehicle {
                        driver,
                        dir,
                        s: front,
                        v,
                        acc: 0.0,
                        lane,
                        change: None,
                        next_decision,
                        track: None,
                    });
                    leader = Some((front - driver.length, v));
                    front -= spacing * uniform(&mut self.rng, 0.6, 1.4);
                }
            }
        }
    }

    /// Runs the warm-up and the recording, handing every finished track to `sink`.
    pub(crate) fn run(mut self, sink: &mut dyn FnMut(Track) -> Result<()>) -> Result<()> {
        let m = u64::from(self.cfg.substeps);
        let warm_steps = (self.cfg.warmup * FRAME_RATE).round() as u64 * m;
        let frames = u64::from(self.cfg.frames());
        let total = warm_steps + (frames - 1) * m;
        for step in 0..=total {
            self.t = (step as f64 - warm_steps as f64) * self.dt;
            self.build_lists();
            self.compute_accelerations();
            if step >= warm_steps && (step - warm_steps) % m == 0 {
                self.record(((step - warm_steps) / m + 1) as u32, sink)?;
            }
            if step == total {
                break;
            }
            self.lane_changes();
            self.integrate();
            self.arrivals();
            self.remove_exited(sink)?;
        }
        for vehicle in &mut self.vehicles {
            if let Some(track) = vehicle.track.take() {
                sink(track)?;
            }
        }
        Ok(())
    }

    fn key(&self, dir: usize, lane: usize) -> usize {
        dir * self.n + lane
    }

    fn order(&self, a: usize, b: usize) -> std::cmp::Ordering {
        self.vehicles[a]
            .s
            .total_cmp(&self.vehicles[b].s)
            .then(a.cmp(&b))
    }

    fn build_lists(&mut self) {
        let mut lists = std::mem::take(&mut self.lists);
        for list in &mut lists {
            list.clear();
        }
        for (i, veh) in self.vehicles.iter().enumerate() {
            lists[self.key(veh.dir, veh.lane)].push(i);
            if let Some(change) = veh.change {
                lists[self.key(veh.dir, change.target)].push(i);
            }
        }
        for list in &mut lists {
            list.sort_by(|&a, &b| self.order(a, b));
        }
        self.lists = lists;
    }

    /// Leader and follower of vehicle `i` in lane list `key` (whether or not `i` is in it).
    fn slot(&self, i: usize, key: usize) -> Slot {
        let list = &self.lists[key];
        let index = list.partition_point(|&j| self.order(j, i).is_lt());
        let after = if list.get(index) == Some(&i) {
            index + 1
        } else {
            index
        };
        Slot {
            leader: list.get(after).copied(),
            follower: index.checked_sub(1).map(|k| list[k]),
            index,
        }
    }

    fn leader(&self, slot: &Slot, key: usize) -> Leader {
        match (slot.leader, self.ghosts[key]) {
            (Some(j), _) => Leader::Vehicle(j),
            (None, Some(g)) => Leader::Ghost(g),
            (None, None) => Leader::Free,
        }
    }

    fn acc_behind(&self, f: usize, leader: Leader) -> f64 {
        let veh = &self.vehicles[f];
        let idm = &veh.driver.idm;
        match leader {
            Leader::Vehicle(j) => {
                let l = &self.vehicles[j];
                idm.acceleration(veh.v, l.rear() - veh.s, veh.v - l.v)
            }
            Leader::Ghost(g) => {
                let v = self.downstream_speed.unwrap_or(veh.v);
                idm.acceleration(veh.v, g.rear - veh.s, veh.v - v)
            }
            Leader::Free => idm.free_acceleration(veh.v),
        }
    }

    fn compute_accelerations(&mut self) {
        let mut acc = std::mem::take(&mut self.acc_buf);
        acc.clear();
        for (i, veh) in self.vehicles.iter().enumerate() {
            let key = self.key(veh.dir, veh.lane);
            let mut a = self.acc_behind(i, self.leader(&self.slot(i, key), key));
            if let Some(change) = veh.change {
                let key = self.key(veh.dir, change.target);
                a = a.min(self.acc_behind(i, self.leader(&self.slot(i, key), key)));
            }
            acc.push(a);
        }
        for (veh, a) in self.vehicles.iter_mut().zip(&acc) {
            veh.acc = *a;
        }
        self.acc_buf = acc;
    }

    /// MOBIL decisions, one vehicle after the other so that each sees the changes before it.
    fn lane_changes(&mut self) {
        for i in 0..self.vehicles.len() {
            let veh = &self.vehicles[i];
            if veh.change.is_some() || self.t < veh.next_decision || veh.v < 1.0 {
                continue;
            }
            let (dir, lane, class) = (veh.dir, veh.lane, veh.driver.class);
            let own_key = self.key(dir, lane);
            let own = self.slot(i, own_key);
            let mut best: Option<(f64, usize, usize)> = None; // (advantage, target, index)
            let candidates = [
                (Side::Right, lane.checked_sub(1)),
                (Side::Left, (lane + 1 < self.n).then_some(lane + 1)),
            ];
            for (side, target) in candidates {
                let Some(target) = target.filter(|&t| self.allowed(class, t)) else {
                    continue;
                };
                let key = self.key(dir, target);
                let slot = self.slot(i, key);
                let veh = &self.vehicles[i];
                if slot
                    .leader
                    .is_some_and(|j| self.vehicles[j].rear() <= veh.s)
                    || slot
                        .follower
                        .is_some_and(|j| self.vehicles[j].s >= veh.rear())
                {
                    continue;
                }
                let new_leader = self.leader(&slot, key);
                let mut acc = LaneChangeAccelerations {
                    driver: veh.acc,
                    driver_after: self.acc_behind(i, new_leader),
                    ..LaneChangeAccelerations::default()
                };
                if let Some(nf) = slot.follower {
                    acc.new_follower = self.acc_behind(nf, new_leader);
                    acc.new_follower_after = self.acc_behind(nf, Leader::Vehicle(i));
                }
                if let Some(of) = own.follower {
                    acc.old_follower = self.acc_behind(of, Leader::Vehicle(i));
                    acc.old_follower_after = self.acc_behind(of, self.leader(&own, own_key));
                }
                let mobil = &veh.driver.mobil;
                if mobil.accepts(&acc, side) {
                    let advantage = mobil.advantage(&acc, side);
                    if best.is_none_or(|(b, _, _)| advantage > b) {
                        best = Some((advantage, target, slot.index));
                    }
                }
            }
            if let Some((_, target, index)) = best {
                let key = self.key(dir, target);
                self.lists[key].insert(index, i);
                let veh = &mut self.vehicles[i];
                veh.change = Some(LaneChange {
                    target,
                    start: self.t,
                    duration: veh.driver.lane_change_duration,
                });
            }
        }
    }

    fn integrate(&mut self) {
        let t_next = self.t + self.dt;
        for k in 0..self.vehicles.len() {
            let veh = &mut self.vehicles[k];
            (veh.s, veh.v) = ballistic_update(veh.s, veh.v, veh.acc, self.dt);
            let Some(change) = veh.change else { continue };
            if t_next - change.start >= change.duration - 1e-9 {
                let cooldown = uniform(&mut self.rng, 2.0, 6.0);
                let veh = &mut self.vehicles[k];
                veh.lane = change.target;
                veh.change = None;
                veh.next_decision = t_next + cooldown;
            }
        }
        if let Some(v) = self.downstream_speed {
            for ghost in self.ghosts.iter_mut().flatten() {
                ghost.rear += v * self.dt;
            }
        }
    }

    /// Poisson arrivals join per-lane queues at the upstream end; the head of each queue enters
    /// when the gap to the lane's last vehicle allows (at most one per lane and step).
    fn arrivals(&mut self) {
        let t_next = self.t + self.dt;
        for dir in 0..2 {
            while self.next_arrival[dir] <= t_next {
                let class = self.sample_class();
                let lanes: Vec<usize> = (0..self.n).filter(|&l| self.allowed(class, l)).collect();
                let lane = lanes[self.rng.random_range(0..lanes.len())];
                let driver = self.sample_driver(class);
                let key = self.key(dir, lane);
                self.queues[key].push_back(driver);
                self.next_arrival[dir] += self.exponential();
            }
        }
        for key in 0..2 * self.n {
            let Some(driver) = self.queues[key].front().copied() else {
                continue;
            };
            let idm = &driver.idm;
            let last = self.lists[key].first().map(|&j| &self.vehicles[j]);
            let v = match last {
                None => idm.v0,
                Some(l) => {
                    let gap = l.rear() - self.s_min;
                    let acceptable =
                        |v: f64| idm.acceleration(v, gap, v - l.v) >= -ENTRY_DECELERATION;
                    let slowest = idm.v0.min(l.v);
                    if acceptable(idm.v0) {
                        idm.v0
                    } else if acceptable(slowest) {
                        // The IDM acceleration falls with v: bisect for the fastest acceptable.
                        let (mut lo, mut hi) = (slowest, idm.v0);
                        for _ in 0..30 {
                            let mid = 0.5 * (lo + hi);
                            if acceptable(mid) { lo = mid } else { hi = mid }
                        }
                        lo
                    } else {
                        continue;
                    }
                }
            };
            self.queues[key].pop_front();
            let next_decision = t_next + uniform(&mut self.rng, 5.0, 8.0);
            self.vehicles.push(Vehicle {
                driver,
                dir: key / self.n,
                s: self.s_min,
                v,
                acc: 0.0,
                lane: key % self.n,
                change: None,
                next_decision,
                track: None,
            });
        }
    }

    fn remove_exited(&mut self, sink: &mut dyn FnMut(Track) -> Result<()>) -> Result<()> {
        let mut k = 0;
        while k < self.vehicles.len() {
            let veh = &self.vehicles[k];
            if veh.rear() > self.s_max {
                let mut veh = self.vehicles.remove(k);
                if self.downstream_speed.is_some() {
                    let ghost = Some(Ghost { rear: veh.rear() });
                    let key = self.key(veh.dir, veh.lane);
                    self.ghosts[key] = ghost;
                    if let Some(change) = veh.change {
                        let key = self.key(veh.dir, change.target);
                        self.ghosts[key] = ghost;
                    }
                }
                if let Some(track) = veh.track.take() {
                    sink(track)?;
                }
            } else {
                k += 1;
            }
        }
        Ok(())
    }

    /// Image-frame centre y, y velocity and y acceleration of vehicle `i` now.
    fn lateral(&self, i: usize) -> (f64, f64, f64) {
        let veh = &self.vehicles[i];
        let (c, dc, ddc) = match veh.change {
            Some(ch) => {
                let (p, dp, ddp) = quintic((self.t - ch.start) / ch.duration);
                let sign = if ch.target > veh.lane { 1.0 } else { -1.0 };
                (
                    veh.lane as f64 + sign * p,
                    sign * dp / ch.duration,
                    sign * ddp / (ch.duration * ch.duration),
                )
            }
            None => (veh.lane as f64, 0.0, 0.0),
        };
        let w = self.cfg.lane_width;
        let offset = veh.driver.lateral_offset;
        if veh.dir == 0 {
            (self.upper[0] + (c + 0.5) * w + offset, w * dc, w * ddc)
        } else {
            (
                self.lower[self.n] - (c + 0.5) * w + offset,
                -w * dc,
                -w * ddc,
            )
        }
    }

    fn lane_id(&self, dir: usize, y: f64) -> u32 {
        let n = self.n as u32;
        if dir == 0 {
            let count = self.upper.iter().filter(|&&m| m <= y).count() as u32;
            (1 + count).clamp(2, n + 1)
        } else {
            let count = self.lower.iter().filter(|&&m| m <= y).count() as u32;
            (n + 2 + count).clamp(n + 3, 2 * n + 2)
        }
    }

    /// Left and right neighbour lane ids of `lane_id` in direction `dir`, 0 when absent.
    fn side_lanes(&self, dir: usize, lane_id: u32) -> (u32, u32) {
        let n = self.n as u32;
        let (lo, hi) = if dir == 0 {
            (2, n + 1)
        } else {
            (n + 3, 2 * n + 2)
        };
        let up = if lane_id > lo { lane_id - 1 } else { 0 };
        let down = if lane_id < hi { lane_id + 1 } else { 0 };
        if dir == 0 { (down, up) } else { (up, down) }
    }

    fn track_id(&self, i: usize) -> u32 {
        self.vehicles[i].track.as_ref().map_or(0, |t| t.id)
    }

    /// (preceding, alongside, following) of visible vehicle `i` in the lane bucket `lane_id`.
    fn adjacent(&self, i: usize, lane_id: u32, centre: f64) -> (u32, u32, u32) {
        if lane_id == 0 {
            return (0, 0, 0);
        }
        let bucket = &self.buckets[lane_id as usize];
        let veh = &self.vehicles[i];
        let q = bucket.partition_point(|&j| self.vehicles[j].s < veh.rear());
        let following = q.checked_sub(1).map_or(0, |k| self.track_id(bucket[k]));
        let (mut preceding, mut alongside, mut best) = (0, 0, f64::INFINITY);
        for &j in &bucket[q..] {
            let other = &self.vehicles[j];
            if other.rear() > veh.s {
                preceding = self.track_id(j);
                break;
            }
            let distance = (other.s - other.driver.length / 2.0 - centre).abs();
            if distance < best {
                best = distance;
                alongside = self.track_id(j);
            }
        }
        (preceding, alongside, following)
    }

    /// Observes the section at frame `frame`: vehicles whose bounding box lies inside it.
    fn record(&mut self, frame: u32, sink: &mut dyn FnMut(Track) -> Result<()>) -> Result<()> {
        let length = self.cfg.section_length;
        let mut visible = std::mem::take(&mut self.visible);
        visible.clear();
        for i in 0..self.vehicles.len() {
            let veh = &mut self.vehicles[i];
            if veh.rear() >= 0.0 && veh.s <= length {
                if veh.track.is_none() {
                    veh.track = Some(Track {
                        id: self.next_track_id,
                        class: veh.driver.class,
                        driving_direction: veh.dir as u8 + 1,
                        length: veh.driver.length,
                        width: veh.driver.width,
                        rows: Vec::new(),
                    });
                    self.next_track_id += 1;
                }
                visible.push(i);
            } else if let Some(track) = veh.track.take() {
                sink(track)?;
            }
        }
        let lateral: Vec<(f64, f64, f64, u32)> = visible
            .iter()
            .map(|&i| {
                let (y, vy, ay) = self.lateral(i);
                (y, vy, ay, self.lane_id(self.vehicles[i].dir, y))
            })
            .collect();
        let mut buckets = std::mem::take(&mut self.buckets);
        for bucket in &mut buckets {
            bucket.clear();
        }
        for (&i, l) in visible.iter().zip(&lateral) {
            buckets[l.3 as usize].push(i);
        }
        for bucket in &mut buckets {
            bucket.sort_by(|&a, &b| self.order(a, b));
        }
        self.buckets = buckets;
        let mut rows = Vec::with_capacity(visible.len());
        for (&i, &(y, vy, ay, lane_id)) in visible.iter().zip(&lateral) {
            let veh = &self.vehicles[i];
            let sign = if veh.dir == 0 { -1.0 } else { 1.0 };
            let centre = veh.s - veh.driver.length / 2.0;
            let bucket = &self.buckets[lane_id as usize];
            let pos = bucket.partition_point(|&j| self.order(j, i).is_lt());
            let preceding = bucket.get(pos + 1).copied();
            let following = pos.checked_sub(1).map(|k| bucket[k]);
            let (mut dhw, mut thw, mut ttc, mut preceding_x_velocity) = (0.0, 0.0, 0.0, 0.0);
            if let Some(p) = preceding {
                let lead = &self.vehicles[p];
                dhw = lead.rear() - veh.s;
                if veh.v > 0.0 {
                    thw = dhw / veh.v;
                }
                if veh.v > lead.v {
                    ttc = dhw / (veh.v - lead.v);
                }
                preceding_x_velocity = sign * lead.v;
            }
            let (left, right) = self.side_lanes(veh.dir, lane_id);
            let (lp, la, lf) = self.adjacent(i, left, centre);
            let (rp, ra, rf) = self.adjacent(i, right, centre);
            rows.push(TrackRow {
                frame,
                x: if veh.dir == 0 {
                    length - veh.s
                } else {
                    veh.rear()
                },
                y: y - veh.driver.width / 2.0,
                x_velocity: sign * veh.v,
                y_velocity: vy,
                x_acceleration: sign * veh.acc,
                y_acceleration: ay,
                front_sight_distance: length - centre,
                back_sight_distance: centre,
                dhw,
                thw,
                ttc,
                preceding_x_velocity,
                preceding_id: preceding.map_or(0, |p| self.track_id(p)),
                following_id: following.map_or(0, |f| self.track_id(f)),
                left_preceding_id: lp,
                left_alongside_id: la,
                left_following_id: lf,
                right_preceding_id: rp,
                right_alongside_id: ra,
                right_following_id: rf,
                lane_id,
            });
        }
        for (&i, row) in visible.iter().zip(rows) {
            if let Some(track) = self.vehicles[i].track.as_mut() {
                track.rows.push(row);
            }
        }
        self.visible = visible;
        Ok(())
    }
}
