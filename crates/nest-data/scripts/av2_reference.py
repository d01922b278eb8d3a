#!/usr/bin/env python3
"""Independent reference for the Argoverse 2 adapter, on the bundled scenarios (data/av2).

Per scenario, read with pyarrow (the tables) and json (the maps), not with nest:
distinct tracks, rows, the focal track id (the `focal_track_id` column) and its position,
velocity and heading at the last observed step, its number of rows, the scored track ids
(object_category 2), the last observed step and the last step of any row, the tracks per
object_type, and the lane segments of the map with their successors; the centreline of every
lane segment comes from the devkit itself, av2.geometry.interpolate.compute_midpoint_line on
the 3-D boundaries with NUM_CENTERLINE_INTERP_PTS points, exactly as
ArgoverseStaticMap.get_lane_segment_centerline calls it (argoverse/av2-api, src/av2/map/map_api.py).

Requirements:  pip install pyarrow av2==0.3.6
Run from the crate directory:  python3 scripts/av2_reference.py
Writes tests/golden/av2_reference.json, which tests/av2.rs compares against.
"""
import collections
import json
import pathlib

import numpy as np
import pyarrow.parquet as pq
from av2.geometry.interpolate import NUM_CENTERLINE_INTERP_PTS, compute_midpoint_line

ROOT = pathlib.Path(__file__).resolve().parent.parent
DATA = ROOT / "data" / "av2"
OUT = ROOT / "tests" / "golden" / "av2_reference.json"


def xyz(polyline):
    return np.array([[p["x"], p["y"], p["z"]] for p in polyline], dtype=float)


def scenario(folder):
    (table_path,) = sorted(folder.glob("scenario_*.parquet"))
    (map_path,) = sorted(folder.glob("log_map_archive_*.json"))
    rows = pq.read_table(table_path).to_pylist()
    focal = rows[0]["focal_track_id"]
    last_observed = max(r["timestep"] for r in rows if r["observed"])
    at_current = [r for r in rows if r["track_id"] == focal and r["timestep"] == last_observed]
    assert len(at_current) == 1, "the focal track has one row at the last observed step"
    f = at_current[0]
    types = {}
    for r in rows:
        types[r["track_id"]] = r["object_type"]
    scored = sorted({r["track_id"] for r in rows if r["object_category"] == 2})

    archive = json.loads(map_path.read_text())
    segments = archive["lane_segments"].values()
    lanes = {}
    for s in segments:
        centre, _ = compute_midpoint_line(
            xyz(s["left_lane_boundary"]),
            xyz(s["right_lane_boundary"]),
            num_interp_pts=NUM_CENTERLINE_INTERP_PTS,
        )
        lanes[str(s["id"])] = {
            "centreline": [[round(float(p[0]), 6), round(float(p[1]), 6)] for p in centre],
            "successors": [str(i) for i in s["successors"]],
            "lane_type": s["lane_type"],
            "is_intersection": s["is_intersection"],
        }
    return {
        "folder": folder.parent.name,
        "scenario_id": rows[0]["scenario_id"],
        "city": rows[0]["city"],
        "rows": len(rows),
        "tracks": len({r["track_id"] for r in rows}),
        "tracks_by_object_type": dict(sorted(collections.Counter(types.values()).items())),
        "focal_track_id": focal,
        "focal_rows": sum(1 for r in rows if r["track_id"] == focal),
        "last_observed_step": last_observed,
        "last_step": max(r["timestep"] for r in rows),
        "focal_at_last_observed": {
            "position": [f["position_x"], f["position_y"]],
            "velocity": [f["velocity_x"], f["velocity_y"]],
            "heading": f["heading"],
        },
        "scored_track_ids": scored,
        "lane_segments": len(archive["lane_segments"]),
        "pedestrian_crossings": len(archive.get("pedestrian_crossings", {})),
        "lanes": lanes,
    }


def dump(out):
    """Pretty JSON with one line per lane segment."""
    compact = lambda v: json.dumps(v, sort_keys=True, separators=(",", ":"))
    parts = []
    for key, s in out.items():
        head = {k: v for k, v in s.items() if k != "lanes"}
        fields = [f"  {json.dumps(k)}: {compact(v)}" for k, v in sorted(head.items())]
        lanes = ",\n".join(f"   {json.dumps(i)}: {compact(l)}" for i, l in sorted(s["lanes"].items()))
        fields.append('  "lanes": {\n' + lanes + "\n  }")
        parts.append(f" {json.dumps(key)}: {{\n" + ",\n".join(fields) + "\n }")
    return "{\n" + ",\n".join(parts) + "\n}\n"


def main():
    out = {}
    for folder in sorted(p for p in DATA.glob("*/*") if p.is_dir()):
        out[f"{folder.parent.name}/{folder.name}"] = scenario(folder)
    OUT.write_text(dump(out))
    for key, s in out.items():
        print(
            f"{key}: {s['tracks']} tracks, focal {s['focal_track_id']} at step "
            f"{s['last_observed_step']} {s['focal_at_last_observed']['position']}, "
            f"{s['lane_segments']} lane segments"
        )


if __name__ == "__main__":
    main()
