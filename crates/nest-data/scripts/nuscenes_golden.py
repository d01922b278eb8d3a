#!/usr/bin/env python3
"""Golden values for the nuScenes adapter from the real nuscenes-devkit, on the hand-built
dataroot tests/fixtures/nuscenes (written by nuscenes_fixture.py). Writes
tests/golden/nuscenes_devkit.json, which tests/nuscenes.rs compares the adapter against.

  python3 -m venv /tmp/nusc && /tmp/nusc/bin/pip install nuscenes-devkit==1.2.0
  /tmp/nusc/bin/python crates/nest-data/scripts/nuscenes_golden.py

What comes from the devkit (nuscenes-devkit 1.2.0):
  * the split: nuscenes.eval.prediction.splits.get_prediction_challenge_split(split, dataroot)
    for 'mini_train' and 'mini_val', in its order (tokens of scenes absent from the tables
    dropped: the devkit returns them but cannot resolve them);
  * per target: PredictHelper.get_past_for_agent(seconds=2) and get_future_for_agent(seconds=6)
    with in_agent_frame False and True; get_velocity_for_agent, get_acceleration_for_agent,
    get_heading_change_rate_for_agent; quaternion_yaw of the target's rotation;
    get_map_name_from_sample_token;
  * lanes: NuScenesMap(dataroot, 'singapore-onenorth') and arcline_path_utils.discretize_lane
    of every lane and lane connector at 1 m and 0.5 m (poses x, y, yaw), get_outgoing_lane_ids;
  * per target, the lanes of the map extent: every discretised (1 m) lane whose points,
    converted with the devkit's convert_global_coords_to_local (heading along +y), have at least
    two consecutive points inside |x| <= 50, -20 <= y <= 80 (PROTOCOLS.md's extent: 50 m to each
    side, 20 m behind, 80 m ahead);
  * per target, the neighbours by the adapter's documented rule, computed from the devkit's
    tables: instances of vehicle.* / human.pedestrian.* categories annotated at one of the 5
    observed samples (the current one and the 4 before it, walking sample prev pointers),
    within 60 m of the target at their last observed sample, nearest first.
"""

import json
import os

import numpy as np
from nuscenes import NuScenes
from nuscenes.eval.common.utils import quaternion_yaw
from nuscenes.eval.prediction.splits import get_prediction_challenge_split
from nuscenes.map_expansion import arcline_path_utils
from nuscenes.map_expansion.map_api import NuScenesMap
from nuscenes.prediction.helper import PredictHelper, convert_global_coords_to_local
from pyquaternion import Quaternion

HERE = os.path.dirname(os.path.abspath(__file__))
DATAROOT = os.path.normpath(os.path.join(HERE, "..", "tests", "fixtures", "nuscenes"))
OUT = os.path.normpath(os.path.join(HERE, "..", "tests", "golden", "nuscenes_devkit.json"))

EXTENT = {"lateral": 50.0, "behind": 20.0, "ahead": 80.0}
RANGE_M = 60.0
HISTORY_SAMPLES = 5


def nan_to_none(v):
    v = float(v)
    return None if np.isnan(v) else v


def arr(a):
    return [[float(c) for c in row] for row in np.asarray(a).reshape(-1, 2)]


def in_extent_run(local: np.ndarray) -> bool:
    inside = (np.abs(local[:, 0]) <= EXTENT["lateral"]) & (local[:, 1] >= -EXTENT["behind"]) & \
             (local[:, 1] <= EXTENT["ahead"])
    return bool(np.any(inside[1:] & inside[:-1]))


def is_agent(category: str) -> bool:
    return category.startswith("vehicle.") or category.startswith("human.pedestrian.")


def main() -> None:
    nusc = NuScenes(version="v1.0-mini", dataroot=DATAROOT, verbose=False)
    helper = PredictHelper(nusc)
    nmap = NuScenesMap(dataroot=DATAROOT, map_name="singapore-onenorth")
    samples = {s["token"] for s in nusc.sample}
    with open(os.path.join(DATAROOT, "fixture.json")) as f:
        agents = json.load(f)  # the fixture's names and kinds of motion (not from the devkit)

    lane_tokens = [r["token"] for r in nmap.lane + nmap.lane_connector]
    lanes = {}
    for token in lane_tokens:
        paths = nmap.arcline_path_3.get(token, [])
        lanes[token] = {
            "poses_1m": [list(map(float, p)) for p in arcline_path_utils.discretize_lane(paths, 1.0)],
            "poses_05m": [list(map(float, p)) for p in arcline_path_utils.discretize_lane(paths, 0.5)],
            "outgoing": nmap.get_outgoing_lane_ids(token),
        }

    splits = {}
    targets = []
    for split in ("mini_train", "mini_val"):
        tokens = get_prediction_challenge_split(split, dataroot=DATAROOT)
        resolved = [t for t in tokens if t.split("_")[1] in samples]
        splits[split] = {"all": tokens, "resolved": resolved}
        for t in resolved:
            inst, sample = t.split("_")
            ann = helper.get_sample_annotation(inst, sample)
            rec = {"token": t, "split": split, "instance": inst, "sample": sample,
                   "agent": agents[inst]["agent"], "motion": agents[inst]["motion"],
                   "timestamp": nusc.get("sample", sample)["timestamp"],
                   "translation": ann["translation"][:2],
                   "yaw": float(quaternion_yaw(Quaternion(ann["rotation"]))),
                   "map_name": helper.get_map_name_from_sample_token(sample),
                   "velocity": nan_to_none(helper.get_velocity_for_agent(inst, sample)),
                   "acceleration": nan_to_none(helper.get_acceleration_for_agent(inst, sample)),
                   "heading_change_rate": nan_to_none(helper.get_heading_change_rate_for_agent(inst, sample))}
            for frame in (False, True):
                key = "agent" if frame else "global"
                rec["past_" + key] = arr(helper.get_past_for_agent(inst, sample, 2, in_agent_frame=frame))
                rec["future_" + key] = arr(helper.get_future_for_agent(inst, sample, 6, in_agent_frame=frame))
            # Lanes in the extent (only where the map expansion exists).
            if rec["map_name"] == nmap.map_name:
                rec["lanes_in_extent"] = sorted(
                    token for token, lane in lanes.items() if len(lane["poses_1m"]) >= 2 and in_extent_run(
                        convert_global_coords_to_local(np.array(lane["poses_1m"])[:, :2],
                                                       ann["translation"], ann["rotation"])))
            else:
                rec["lanes_in_extent"] = []
            # Neighbours: the 5 observed samples, walking prev pointers.
            observed = [sample]
            while len(observed) < HISTORY_SAMPLES and nusc.get("sample", observed[-1])["prev"]:
                observed.append(nusc.get("sample", observed[-1])["prev"])
            last = {}
            for s in reversed(observed):  # oldest first: later samples overwrite
                for a in helper.get_annotations_for_sample(s):
                    if a["instance_token"] != inst and is_agent(a["category_name"]):
                        last[a["instance_token"]] = a["translation"][:2]
            origin = np.array(ann["translation"][:2])
            dist = sorted((float(np.linalg.norm(np.array(p) - origin)), i) for i, p in last.items())
            rec["neighbours"] = [i for d, i in dist if d <= RANGE_M]
            targets.append(rec)

    out = {"devkit": "nuscenes-devkit 1.2.0", "dataroot": "tests/fixtures/nuscenes", "version": "v1.0-mini",
           "splits": splits, "targets": targets, "lanes": lanes}
    os.makedirs(os.path.dirname(OUT), exist_ok=True)
    with open(OUT, "w") as f:
        json.dump(out, f, indent=1)
        f.write("\n")
    print("wrote", OUT, len(targets), "targets", len(lanes), "lanes")


if __name__ == "__main__":
    main()
