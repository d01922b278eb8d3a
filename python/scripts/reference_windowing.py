"""A pandas + numpy reference of nest-data's sample windowing (ETH/UCY and highD).

This is the preprocessing a research code base usually carries in Python: pandas reads the
raw files and groups the rows by agent, numpy builds the frames of every window (dense
``[agents, frames]`` tables with NaN where an agent is not annotated, then per sample the
target frame, the neighbour selection, the finite differences and the lane resampling,
vectorised over agents). It is written to give the *same collated arrays* as the Rust
crate (``crates/nest-data``: ``eth_ucy.rs``, ``highd/reader.rs``, ``windows.rs``,
``sample.rs``, ``batch.rs``), the arrays that ``cargo xtask data batch`` writes and that
``nest_rs.Dataset`` returns; ``python/tests/test_reference_windowing.py`` checks them
against the Rust batch files, and ``python/scripts/bench_loader.py`` times both.

What it reproduces (the Rust sources are the specification):

- ETH/UCY (Social-GAN windows): per file, windows of ``T_h + T_f`` consecutive *distinct
  annotated frames*, step 1; targets are the pedestrians annotated at every frame of the
  window, a window is kept with at least two targets, samples in (file, window, pedestrian
  id) order; the fold's files as ``eth_ucy::fold_files``.
- highD: one recording's three CSV files; box centres, both driving directions mapped to
  "traffic drives towards +x" (direction 1 ``(x, y) -> (-x, y)``, direction 2
  ``(x, y) -> (x, -y)``, velocities and accelerations alike), one scene per direction, lanes
  from the lane markings (``lanes_of``); 25 Hz taken every ``25 / rate_hz``-th frame, current
  frames ``stride`` steps apart (``windows::current_frames``).
- Samples (``SceneIndex::build``): target frame at the target's current position, heading
  from its velocity (else its displacement, else +x); neighbours = agents annotated at some
  observed step, distance at their last observed step, kept within ``range_m``, nearest
  first (ties by track order), at most ``max_agents - 1``; velocities recorded (highD) or
  backward / forward finite differences over the sampled steps with the real time between
  their frames (ETH/UCY), accelerations likewise; headings from the velocity above
  0.2 m/s, carried from the nearest step otherwise; features cast to f32 at the end.
- Collation (``Batch::collate``): ``N`` the most agents of the batch, ``L`` the most lanes,
  lanes as ``[x, y, dx, dy]`` with ``(dx, dy)`` to the next point (f32 differences).

Only the sample spec's ``Kinematics::Recorded`` (the shipped checkpoints, format 1) is
implemented; the ``lane_extent`` option (nuScenes) is not.

Floating point: every quantity is computed in f64 with the same operations in the same order
as the Rust code (numpy's elementwise ``+ - * /`` are IEEE like Rust's, ``np.cumsum`` adds
left to right like the Rust loop), numbers are parsed by pandas' default parser (on these files
every value equals the correctly rounded one of ``float_precision="round_trip"``, i.e. Rust's
``str::parse::<f64>``; that option is deprecated in pandas 3), and the transcendental
functions (``sin``, ``cos``, ``atan2``, ``hypot``) are numpy's, which agree with glibc's (what
Rust calls) on these inputs. So the arrays are equal bit for bit; the test checks it.

Usage::

    ref = EthUcyReference.load("crates/nest-data/data/eth_ucy", "univ", "test",
                               spec_from_checkpoint("weights/eth_ucy-univ.safetensors", "eth_ucy"))
    ref = HighdReference.load("/tmp/hb-gen", spec_from_checkpoint("weights/highway.safetensors", "highd"),
                              stride=5)
    batch = ref.collate(range(64))        # dict of numpy arrays, as the Rust batch
    for batch in ref.batches(64): ...
"""

from __future__ import annotations

import json
import math
import struct
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Iterable, Iterator, Optional, Sequence

import numpy as np
import pandas as pd

__all__ = [
    "ETH_UCY_FRAME_RATE",
    "EthUcyReference",
    "HighdReference",
    "Scene",
    "Spec",
    "eth_ucy_fold_files",
    "spec_from_checkpoint",
]

#: Frames per second of the ETH/UCY frame counter (``eth_ucy::FRAME_RATE``).
ETH_UCY_FRAME_RATE = 25.0
#: ``sample::HEADING_MIN_SPEED``.
HEADING_MIN_SPEED = 0.2
#: ``AgentClass::index``.
CLASS_INDEX = {"vehicle": 0, "pedestrian": 1, "cyclist": 2, "other": 3}
#: highD ``class`` column values (``parse_tracks_meta``).
HIGHD_CLASSES = {
    **dict.fromkeys(
        ["Car", "Truck", "Bus", "Motorcycle", "car", "truck", "bus", "truck_bus", "van", "motorcycle"],
        "vehicle",
    ),
    "Pedestrian": "pedestrian",
    "pedestrian": "pedestrian",
    "Bicycle": "cyclist",
    "bicycle": "cyclist",
}
#: ``highd::reader::LANE_POINT_SPACING`` / ``MAX_LANE_POINTS``.
LANE_POINT_SPACING = 5.0
MAX_LANE_POINTS = 10_000

_ETH_UCY_STEMS = [
    "biwi_eth",
    "biwi_hotel",
    "crowds_zara01",
    "crowds_zara02",
    "crowds_zara03",
    "students001",
    "students003",
    "uni_examples",
]
_ETH_UCY_TEST = {
    "eth": ["biwi_eth"],
    "hotel": ["biwi_hotel"],
    "univ": ["students001", "students003"],
    "zara1": ["crowds_zara01"],
    "zara2": ["crowds_zara02"],
}

# The transcendental functions: numpy's ufuncs. On the files of the test (numpy 2.4, x86-64
# without AVX-512) they give the Rust arrays bit for bit, as glibc's scalar functions do
# (``math.sin`` ..., the functions Rust's ``f64`` methods call); the test would show a
# numpy build whose SIMD kernels round differently.
_sin, _cos, _atan2, _hypot = np.sin, np.cos, np.arctan2, np.hypot


def _f64(ufunc, *args) -> np.ndarray:
    return np.asarray(ufunc(*args), dtype=np.float64)


@dataclass(frozen=True)
class Spec:
    """The fields of ``nest_data::SampleSpec`` the reference uses."""

    history: int
    future: int
    rate_hz: float
    range_m: float
    max_agents: int
    max_lanes: int
    lane_points: int

    @property
    def dt(self) -> float:
        return 1.0 / self.rate_hz


#: ``SampleSpec::eth_ucy()`` and ``SampleSpec::highd()``.
PRESETS = {
    "eth_ucy": Spec(8, 12, 2.5, 1e9, 128, 0, 0),
    "highd": Spec(16, 25, 5.0, 100.0, 32, 8, 20),
}


def _safetensors_metadata(path: str | Path) -> dict[str, str]:
    with open(path, "rb") as f:
        (n,) = struct.unpack("<Q", f.read(8))
        header = json.loads(f.read(n))
    return header.get("__metadata__", {})


def spec_from_checkpoint(path: str | Path, dataset: str) -> Spec:
    """``NestConfig::sample_spec`` of the dataset preset: ``max_agents`` lowered to the
    checkpoint's, its ``t_h`` / ``t_f`` checked; only the recorded kinematics."""
    config = json.loads(_safetensors_metadata(path)["config"])
    base = PRESETS[dataset]
    if (config.get("t_h"), config.get("t_f")) != (base.history, base.future):
        raise ValueError(f"{path}: t_h/t_f {config.get('t_h')}/{config.get('t_f')} differ from {dataset}")
    kin = config.get("kinematics", "recorded")
    if kin not in (None, "recorded"):
        raise NotImplementedError(f"{path}: kinematics {kin!r} (the reference has the recorded ones)")
    n = config.get("max_agents")
    return replace(base, max_agents=min(base.max_agents, n) if n else base.max_agents)


@dataclass
class Scene:
    """One file or one driving direction as dense tables, agents x frames (one extra
    column at the end that is never annotated: a frame beyond the recording)."""

    scene_id: str
    frame_rate: float
    ids: list[str]  # [A], numeric order of the dataset's ids (the Rust track order)
    classes: np.ndarray  # [A] i64
    x: np.ndarray  # [A, F + 1] f64, NaN where not annotated
    y: np.ndarray
    present: np.ndarray  # [A, F + 1] bool
    vx: Optional[np.ndarray] = None  # recorded kinematics (highD)
    vy: Optional[np.ndarray] = None
    ax: Optional[np.ndarray] = None
    ay: Optional[np.ndarray] = None
    lanes: Sequence[tuple[str, np.ndarray]] = ()  # (id, centreline [P, 2])
    frames: Optional[np.ndarray] = None  # ETH/UCY: the frame number of each column


# --------------------------------------------------------------------------------------------
# Sample building (SceneIndex::build)
# --------------------------------------------------------------------------------------------


def _finite_differences(vx, vy, valid, frames, rate):
    """``finite_differences`` over the sampled steps, vectorised over agents: backward where
    the previous step has a value, forward where only the next one has, 0 when isolated,
    NaN where the step has no value. ``vx, vy, valid: [n, T]``, ``frames: [T]``."""
    dt = (frames[1:] - frames[:-1]).astype(np.float64) / rate  # [T - 1]
    out = []
    for v in (vx, vy):
        diff = (v[:, 1:] - v[:, :-1]) / dt  # [n, T - 1]
        prev = np.zeros_like(valid)
        prev[:, 1:] = valid[:, :-1]
        nxt = np.zeros_like(valid)
        nxt[:, :-1] = valid[:, 1:]
        back = np.zeros_like(v)
        back[:, 1:] = diff
        fwd = np.zeros_like(v)
        fwd[:, :-1] = diff
        res = np.where(prev, back, np.where(nxt, fwd, 0.0))
        out.append(np.where(valid, res, np.nan))
    return out[0], out[1]


def _nearest_order(t: int) -> list[np.ndarray]:
    """For each step k, the other steps by distance, earlier first on ties (``headings``)."""
    return [
        np.array([j for d in range(1, t) for j in (k - d, k + d) if 0 <= j < t], dtype=np.int64)
        for k in range(t)
    ]


def _headings(vx, vy, valid, order):
    """``headings``: from the velocity above the minimum speed, else carried from the
    nearest step with one; NaN where none (or the step is masked)."""
    speed = _f64(_hypot, vx, vy)
    own_ok = valid & (speed > HEADING_MIN_SPEED)
    own = np.full(vx.shape, np.nan)
    if own_ok.any():
        own[own_ok] = _f64(_atan2, vy[own_ok], vx[own_ok])
    head = own.copy()
    for k, others in enumerate(order):
        need = valid[:, k] & ~own_ok[:, k]
        if not need.any() or others.size == 0:
            continue
        ok = own_ok[need][:, others]  # [m, T - 1]
        has = ok.any(axis=1)
        first = others[ok.argmax(axis=1)]
        rows = np.nonzero(need)[0]
        head[rows[has], k] = own[rows[has], first[has]]
    return head


def _resample(poly: np.ndarray, n: int) -> np.ndarray:
    """``sample::resample``: ``n`` points evenly spaced by arc length, f32."""
    seg_len = _f64(_hypot, poly[1:, 0] - poly[:-1, 0], poly[1:, 1] - poly[:-1, 1])
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    total = cum[-1]
    if n == 1:
        s = np.zeros(1)
    else:
        s = total * np.arange(n, dtype=np.float64) / float(n - 1)
    seg = np.minimum(np.searchsorted(cum[1:], s, side="left"), len(cum) - 2)
    length = cum[seg + 1] - cum[seg]
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(length > 0.0, np.clip((s - cum[seg]) / np.where(length > 0, length, 1.0), 0.0, 1.0), 0.0)
    a, b = poly[seg], poly[seg + 1]
    return np.stack([a[:, 0] + u * (b[:, 0] - a[:, 0]), a[:, 1] + u * (b[:, 1] - a[:, 1])], axis=1).astype(
        np.float32
    )


def _nearby_lanes(scene: Scene, origin, s, c, spec: Spec) -> list[np.ndarray]:
    """``nearby_lanes`` with the ``range_m`` disc (no lane extent)."""
    if spec.max_lanes == 0:
        return []
    found = []
    for lane_id, line in scene.lanes:
        dx, dy = line[:, 0] - origin[0], line[:, 1] - origin[1]
        local = np.stack([c * dx + s * dy, -s * dx + c * dy], axis=1)
        dist = _f64(_hypot, local[:, 0], local[:, 1])
        inside = dist <= spec.range_m
        # The longest run of consecutive points inside (the first of equal length).
        best = (0, 0)
        edges = np.diff(np.concatenate([[0], inside.astype(np.int8), [0]]))
        for a, b in zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]):
            if b - a > best[1] - best[0]:
                best = (a, b)
        if best[1] - best[0] < 2:
            continue
        d = float(dist[best[0] : best[1]].min())
        found.append((d, lane_id, _resample(local[best[0] : best[1]], spec.lane_points)))
    found.sort(key=lambda t: (t[0], t[1]))
    return [pts for _, _, pts in found[: spec.max_lanes]]


def build_sample(scene: Scene, target: int, cols: np.ndarray, frames: np.ndarray, spec: Spec, order) -> dict:
    """The sample of agent ``target`` over the window's columns ``cols`` (frame numbers
    ``frames``, both ``[T_h + T_f]``), as ``SceneIndex::build``."""
    th = spec.history
    hist, fut = cols[:th], cols[th:]
    hist_frames = frames[:th]
    rate = scene.frame_rate

    # Neighbours: annotated at some observed step, distance at the last one.
    seen = scene.present[:, hist]  # [A, T_h]
    any_seen = seen.any(axis=1)
    any_seen[target] = False
    cand = np.nonzero(any_seen)[0]
    last = th - 1 - seen[cand, ::-1].argmax(axis=1)
    cur = hist[th - 1]
    ox, oy = scene.x[target, cur], scene.y[target, cur]
    lx, ly = scene.x[cand, hist[last]], scene.y[cand, hist[last]]
    dist = _f64(_hypot, lx - ox, ly - oy)
    keep = dist <= spec.range_m
    cand, dist = cand[keep], dist[keep]
    picked = cand[np.lexsort((cand, dist))][: spec.max_agents - 1]
    agents = np.concatenate([[target], picked]).astype(np.int64)

    # Positions and kinematics at the observed steps, every agent at once.
    valid = scene.present[np.ix_(agents, hist)]
    px, py = scene.x[np.ix_(agents, hist)], scene.y[np.ix_(agents, hist)]
    if scene.vx is not None:
        vx, vy = scene.vx[np.ix_(agents, hist)], scene.vy[np.ix_(agents, hist)]
    else:
        vx, vy = _finite_differences(px, py, valid, hist_frames, rate)
    if scene.ax is not None:
        ax, ay = scene.ax[np.ix_(agents, hist)], scene.ay[np.ix_(agents, hist)]
    else:
        ax, ay = _finite_differences(vx, vy, valid, hist_frames, rate)

    # Target heading (target_heading: velocity, else displacement, else +x).
    tvx, tvy = vx[0, th - 1], vy[0, th - 1]
    if math.hypot(tvx, tvy) > HEADING_MIN_SPEED:
        heading = math.atan2(tvy, tvx)
    else:
        first = int(np.argmax(valid[0]))
        ddx, ddy = px[0, th - 1] - px[0, first], py[0, th - 1] - py[0, first]
        heading = math.atan2(ddy, ddx) if math.hypot(ddx, ddy) > 0.1 else 0.0
    s, c = math.sin(heading), math.cos(heading)

    head = _headings(vx, vy, valid, order)
    h = np.where(np.isnan(head), 0.0, head - heading)
    dx, dy = px - ox, py - oy
    feats = np.stack(
        [
            c * dx + s * dy,
            -s * dx + c * dy,
            c * vx + s * vy,
            -s * vx + c * vy,
            c * ax + s * ay,
            -s * ax + c * ay,
            _f64(_sin, h),
            _f64(_cos, h),
        ],
        axis=-1,
    ).astype(np.float32)
    feats[~valid] = 0.0

    fmask = scene.present[target, fut]
    fx, fy = scene.x[target, fut] - ox, scene.y[target, fut] - oy
    future = np.stack([c * fx + s * fy, -s * fx + c * fy], axis=-1).astype(np.float32)
    future[~fmask] = 0.0

    return {
        "id": f"{scene.scene_id}/{int(frames[th - 1])}/{scene.ids[target]}",
        "agents": feats,
        "mask": valid,
        "classes": scene.classes[agents],
        "agent_ids": [scene.ids[a] for a in agents],
        "future": future,
        "future_mask": fmask,
        "lanes": _nearby_lanes(scene, (ox, oy), s, c, spec),
        "frame": [float(ox), float(oy), float(heading)],
    }


def collate(samples: Sequence[dict], dt: float, n_agents: Optional[int] = None, n_lanes: Optional[int] = None) -> dict:
    """``Batch::collate``: pads to the most agents / lanes of the batch (or the given
    widths, for comparing a part of a batch). Arrays as the batch file stores them."""
    b = len(samples)
    th, tf = samples[0]["agents"].shape[1], samples[0]["future"].shape[0]
    n = max(max(s["agents"].shape[0] for s in samples), 1) if n_agents is None else n_agents
    nl = max(len(s["lanes"]) for s in samples) if n_lanes is None else n_lanes
    p = next((s["lanes"][0].shape[0] for s in samples if s["lanes"]), 0)
    agents = np.zeros((b, n, th, 8), np.float32)
    agent_mask = np.zeros((b, n, th), np.float32)
    agent_valid = np.zeros((b, n), np.float32)
    agent_class = np.zeros((b, n), np.int64)
    future = np.zeros((b, tf, 2), np.float32)
    future_mask = np.zeros((b, tf), np.float32)
    lanes = np.zeros((b, nl, p, 4), np.float32)
    lane_valid = np.zeros((b, nl), np.float32)
    for i, s in enumerate(samples):
        k = s["agents"].shape[0]
        agents[i, :k] = s["agents"]
        agent_mask[i, :k] = s["mask"]
        agent_valid[i, :k] = 1.0
        agent_class[i, :k] = s["classes"]
        future[i] = s["future"]
        future_mask[i] = s["future_mask"]
        for j, pts in enumerate(s["lanes"]):
            lane_valid[i, j] = 1.0
            lanes[i, j, :, :2] = pts
            if p > 1:
                d = np.empty_like(pts)
                d[:-1] = pts[1:] - pts[:-1]  # to the next point (f32)
                d[-1] = pts[-1] - pts[-2]  # the last point: from the previous one
            else:
                d = np.zeros_like(pts)
            lanes[i, j, :, 2:] = d
    out = {
        "agents": agents,
        "agent_mask": agent_mask,
        "agent_valid": agent_valid,
        "agent_class": agent_class,
        "future": future,
        "future_mask": future_mask,
        "sample_ids": [s["id"] for s in samples],
        "agent_ids": [s["agent_ids"] for s in samples],
        "frames": np.array([s["frame"] for s in samples], dtype=np.float64),
        "dt": dt,
    }
    if nl > 0 and p > 0:
        out["lanes"] = lanes
        out["lane_valid"] = lane_valid
    return out


class _Reference:
    """Entries ``(scene, target, cols, frames)`` and the spec; builds and collates."""

    def __init__(self, scenes: list[Scene], entries: list[tuple[int, int, np.ndarray, np.ndarray]], spec: Spec):
        self.scenes = scenes
        self.entries = entries
        self.spec = spec
        self._order = _nearest_order(spec.history)

    def __len__(self) -> int:
        return len(self.entries)

    def sample(self, i: int) -> dict:
        si, target, cols, frames = self.entries[i]
        return build_sample(self.scenes[si], target, cols, frames, self.spec, self._order)

    def samples(self, indices: Optional[Iterable[int]] = None) -> list[dict]:
        idx = range(len(self)) if indices is None else indices
        return [self.sample(i) for i in idx]

    def collate(self, indices: Iterable[int], **pad) -> dict:
        return collate(self.samples(indices), self.spec.dt, **pad)

    def batches(self, batch_size: int) -> Iterator[dict]:
        """Every sample once, in order, ``batch_size`` at a time (the last batch partial)."""
        for start in range(0, len(self), batch_size):
            yield self.collate(range(start, min(start + batch_size, len(self))))


# --------------------------------------------------------------------------------------------
# ETH/UCY
# --------------------------------------------------------------------------------------------


def eth_ucy_fold_files(fold: str, split: str) -> list[str]:
    """``eth_ucy::fold_files``."""
    test = _ETH_UCY_TEST[fold]
    if split == "test":
        return [f"{s}.txt" for s in test]
    return [f"{s}_{split}.txt" for s in _ETH_UCY_STEMS if s not in test]


def read_eth_ucy_file(path: Path) -> Scene:
    """One ``frame ped x y`` file as a scene; the columns are its distinct frames."""
    df = pd.read_csv(
        path, sep=r"\s+", header=None, names=["frame", "ped", "x", "y"]
    )
    df["frame"] = df["frame"].astype(np.int64)
    df["ped"] = df["ped"].astype(np.int64)
    frames = np.unique(df["frame"].to_numpy())
    peds = sorted(df["ped"].unique())
    a, f = len(peds), len(frames)
    x = np.full((a, f + 1), np.nan)
    y = np.full((a, f + 1), np.nan)
    present = np.zeros((a, f + 1), bool)
    for i, (ped, rows) in enumerate(df.groupby("ped", sort=True)):
        cols = np.searchsorted(frames, rows["frame"].to_numpy())
        x[i, cols] = rows["x"].to_numpy()
        y[i, cols] = rows["y"].to_numpy()
        present[i, cols] = True
    scene = Scene(
        scene_id=path.name,
        frame_rate=ETH_UCY_FRAME_RATE,
        ids=[str(p) for p in peds],
        classes=np.full(a, CLASS_INDEX["pedestrian"], np.int64),
        x=x,
        y=y,
        present=present,
        frames=frames,
    )
    return scene


class EthUcyReference(_Reference):
    """One fold's split, Social-GAN windows (``eth_ucy::EthUcy``)."""

    @classmethod
    def load(cls, root: str | Path, fold: str, split: str, spec: Spec) -> "EthUcyReference":
        root = Path(root)
        seq = spec.history + spec.future
        scenes, entries = [], []
        for name in eth_ucy_fold_files(fold, split):
            scene = read_eth_ucy_file(root / name)
            si = len(scenes)
            scenes.append(scene)
            frames = scene.frames
            f = len(frames)
            if f < seq:
                continue
            # Annotated at every frame of the window starting at each column.
            cs = np.concatenate([np.zeros((len(scene.ids), 1), np.int64), np.cumsum(scene.present[:, :f], axis=1)], axis=1)
            full = (cs[:, seq:] - cs[:, : f - seq + 1]) == seq  # [A, windows]
            for start in range(f - seq + 1):
                targets = np.nonzero(full[:, start])[0]
                if len(targets) < 2:
                    continue
                cols = np.arange(start, start + seq)
                for t in targets:
                    entries.append((si, int(t), cols, frames[cols]))
        return cls(scenes, entries, spec)


# --------------------------------------------------------------------------------------------
# highD
# --------------------------------------------------------------------------------------------


def _markings(text) -> list[float]:
    return [float(v) for v in str(text).split(";") if v.strip()]


def _lanes_of(markings: list[float], first_id: int, x0: float, x1: float, direction: int):
    """``highd::reader::lanes_of``: centrelines between consecutive markings."""
    n = int(min(max(math.ceil((x1 - x0) / LANE_POINT_SPACING), 1.0), MAX_LANE_POINTS)) + 1
    xs = x0 + (x1 - x0) * np.arange(n, dtype=np.float64) / float(n - 1)
    lanes = []
    for k in range(len(markings) - 1):
        yc = (markings[k] + markings[k + 1]) / 2.0
        if direction == 1:
            pts = np.stack([-xs, np.full(n, yc)], axis=1)[::-1]
        else:
            pts = np.stack([xs, np.full(n, -yc)], axis=1)
        lanes.append((str(first_id + k), np.ascontiguousarray(pts)))
    return lanes


class HighdReference(_Reference):
    """One highD-format recording (``highd::Highd`` with ``split all`` of one recording)."""

    @classmethod
    def load(cls, directory: str | Path, spec: Spec, stride: int = 1, recording: int = 1) -> "HighdReference":
        d = Path(directory)
        rec = pd.read_csv(d / f"{recording:02}_recordingMeta.csv").iloc[0]
        meta = pd.read_csv(d / f"{recording:02}_tracksMeta.csv", skipinitialspace=True)
        tracks = pd.read_csv(
            d / f"{recording:02}_tracks.csv",
            usecols=["frame", "id", "x", "y", "width", "height", "xVelocity", "yVelocity", "xAcceleration", "yAcceleration"],
            skipinitialspace=True,
        )
        frame_rate = float(rec["frameRate"])
        ratio = frame_rate / spec.rate_hz
        if abs(ratio - round(ratio)) > 1e-9 or ratio < 1.0:
            raise ValueError(f"{frame_rate} Hz is not a multiple of {spec.rate_hz} Hz")
        step = int(round(ratio))
        every = step * stride
        th = spec.history

        # Box centres (the upper-left corner plus half the box), in the file's frame.
        tracks["xc"] = tracks["x"] + tracks["width"] / 2.0
        tracks["yc"] = tracks["y"] + tracks["height"] / 2.0
        direction = meta.set_index("id")["drivingDirection"]
        kind = meta.set_index("id")["class"].map(HIGHD_CLASSES)
        # The lanes' x extent: every row's box, with the vehicle's last length (reader.rs).
        last_len = tracks.groupby("id")["width"].transform("last")
        x0 = float((tracks["xc"] - last_len / 2.0).min())
        x1 = float((tracks["xc"] + last_len / 2.0).max())
        f0, f1 = int(tracks["frame"].min()), int(tracks["frame"].max())
        nf = f1 - f0 + 1
        with_rows = set(tracks["id"].unique().tolist())
        upper, lower = _markings(rec["upperLaneMarkings"]), _markings(rec["lowerLaneMarkings"])

        scenes, entries = [], []
        for dirn in (1, 2):
            sx, sy = (-1.0, 1.0) if dirn == 1 else (1.0, -1.0)
            ids = sorted(int(i) for i in direction.index[direction == dirn] if i in with_rows)
            a = len(ids)
            arrays = {k: np.full((a, nf + 1), np.nan) for k in ("x", "y", "vx", "vy", "ax", "ay")}
            present = np.zeros((a, nf + 1), bool)
            sub = tracks[tracks["id"].isin(ids)]
            per_track = []
            for i, (vid, rows) in enumerate(sub.groupby("id", sort=True)):
                cols = rows["frame"].to_numpy() - f0
                arrays["x"][i, cols] = rows["xc"].to_numpy() * sx
                arrays["y"][i, cols] = rows["yc"].to_numpy() * sy
                arrays["vx"][i, cols] = rows["xVelocity"].to_numpy() * sx
                arrays["vy"][i, cols] = rows["yVelocity"].to_numpy() * sy
                arrays["ax"][i, cols] = rows["xAcceleration"].to_numpy() * sx
                arrays["ay"][i, cols] = rows["yAcceleration"].to_numpy() * sy
                present[i, cols] = True
                per_track.append((i, rows["frame"].to_numpy()))
            lanes = (
                _lanes_of(upper, 2, x0, x1, 1) if dirn == 1 else _lanes_of(lower, len(upper) + 2, x0, x1, 2)
            )
            scene = Scene(
                scene_id=f"highd/{int(rec['id']):02}/dir{dirn}",
                frame_rate=frame_rate,
                ids=[str(i) for i in ids],
                classes=np.array([CLASS_INDEX[kind[i]] for i in ids], np.int64),
                present=present,
                lanes=lanes,
                **arrays,
            )
            si = len(scenes)
            scenes.append(scene)
            offsets = (np.arange(th + spec.future) - (th - 1)) * step
            for i, fr in per_track:
                # windows::current_frames
                start = fr[0] + (th - 1) * step
                last = fr[-1]
                for c in fr:
                    if c < start or (c - start) % every or c + step > last:
                        continue
                    wf = c + offsets
                    cols = np.where((wf >= f0) & (wf <= f1), wf - f0, nf)
                    if present[i, cols[: th + 1]].all():
                        entries.append((si, i, cols, wf))
        return cls(scenes, entries, spec)
