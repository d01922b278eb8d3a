#!/usr/bin/env python3
"""Writes a small hand-built nuScenes dataroot, in the genuine v1.0 schema, to
crates/nest-data/tests/fixtures/nuscenes/ (committed). Standard library only.

The real dataset may not be redistributed, so the adapter is tested on this. The layout and the
fields are those of the nuScenes devkit (nuscenes-devkit 1.2.0: nuscenes/nuscenes.py loads the 13
tables below, prediction/helper.py walks sample_annotation prev/next, map_expansion/map_api.py
reads the expansion layers, eval/prediction/splits.py reads prediction_scenes.json):

  v1.0-mini/{category,attribute,visibility,instance,sensor,calibrated_sensor,ego_pose,log,scene,
             sample,sample_data,sample_annotation,map}.json
  maps/<token>.png                       the raster map masks the map table names (1x1 here)
  maps/expansion/singapore-onenorth.json map expansion v1.3 (lanes, lane connectors,
                                         arcline_path_3, connectivity, and the geometric layers
                                         they reference)
  maps/prediction/prediction_scenes.json scene name -> ["<instance>_<sample>", ...]
  fixture.json                           not part of the format: instance token -> the
                                         fixture's name and kind of motion, for the tests

The sensor tables (sensor, calibrated_sensor, ego_pose, sample_data) are empty lists: no sensor
data comes with this dataroot. Everything else is filled consistently (prev / next chains,
nbr_annotations, first / last tokens).

Content: scene names from the devkit's v1.0-mini split lists so that
get_prediction_challenge_split('mini_train' / 'mini_val') selects them:
  scene-0061 (mini_train, singapore-onenorth): 20 samples; a car on a straight line, a truck on
      a circle with one missing annotation (sample 6) and a pitched / rolled box, a pedestrian
      annotated at samples 3..15 only, an accelerating bicycle, a traffic cone (not an agent),
      a car 150 m away (out of range);
  scene-0553 (mini_train, boston-seaport): 18 samples, a decelerating car and a standing
      pedestrian; there is no boston-seaport map expansion, so its samples have no lanes;
  scene-0103 (mini_val, singapore-onenorth): 20 samples, a car turning left on a circle of
      15 m and a car driving straight;
  prediction_scenes.json also lists scene-0796 (mini_train), which is not in the tables
      (as the full prediction_scenes.json is on v1.0-mini).
Keyframe timestamps are 0.5 s apart with a fixed jitter of up to +-11 ms.

Run: python3 crates/nest-data/scripts/nuscenes_fixture.py
"""

import hashlib
import json
import math
import os
import struct
import zlib

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.join(HERE, "..", "tests", "fixtures", "nuscenes")
VERSION = "v1.0-mini"

JITTER_US = [0, 9000, -7000, 3000, -11000, 6000, 2000, -4000, 8000, -5000,
             1000, -2000, 7000, -6000, 4000, -3000, 5000, -8000, 0, 2000]


def tok(*parts) -> str:
    """A 32-hex-digit token, as the dataset's, derived from a readable name."""
    return hashlib.md5("/".join(str(p) for p in parts).encode()).hexdigest()


def quaternion(yaw: float, pitch: float = 0.0, roll: float = 0.0):
    """[w, x, y, z] of the rotation Rz(yaw) Ry(pitch) Rx(roll) (box frame -> global)."""
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    return [cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy]


# ---------------------------------------------------------------------------------------------
# Motions: t (seconds since the scene's first sample) -> (x, y, yaw[, pitch, roll])

def straight(x0, y0, heading, v0, a=0.0):
    def f(t):
        f.kind = "straight"
        s = v0 * t + 0.5 * a * t * t
        return x0 + s * math.cos(heading), y0 + s * math.sin(heading), heading
    return f


def circle(cx, cy, r, phi0, omega, tilt=(0.0, 0.0)):
    """Counter-clockwise (omega > 0) or clockwise motion on a circle, heading tangent."""
    def f(t):
        f.kind = "circle"
        phi = phi0 + omega * t
        yaw = phi + math.copysign(math.pi / 2, omega)
        return cx + r * math.cos(phi), cy + r * math.sin(phi), yaw, tilt[0], tilt[1]
    return f


def standing(x, y, yaw):
    def f(t):
        f.kind = "standing"
        return x, y, yaw
    return f


CATEGORIES = [
    ("vehicle.car", "Vehicle designed primarily for personal use."),
    ("vehicle.truck", "Vehicles primarily designed to haul cargo."),
    ("vehicle.bicycle", "Human or electric powered 2-wheeled vehicle."),
    ("human.pedestrian.adult", "Adult subcategory."),
    ("movable_object.trafficcone", "All types of traffic cone."),
]

ATTRIBUTES = {
    "vehicle.moving": "Vehicle is moving.",
    "vehicle.parked": "Vehicle is stationary (usually for longer duration) with no immediate intent to move.",
    "cycle.with_rider": "There is a rider on the bicycle or motorcycle.",
    "pedestrian.moving": "The human is moving.",
    "pedestrian.standing": "The human is standing.",
}

# scene name, location, log date, number of samples, first timestamp, agents
# agent: (name, category, size [w, l, h], motion, annotated sample indices)
SCENES = [
    ("scene-0061", "singapore-onenorth", "2018-07-24", 20, 1532402927647951, [
        ("car_a", "vehicle.car", [1.9, 4.6, 1.6], straight(600.0, 1200.0, math.radians(30), 10.0), range(20)),
        ("truck_b", "vehicle.truck", [2.5, 7.2, 3.1],
         circle(640.0, 1150.0, 40.0, math.radians(200), 0.2, tilt=(0.02, -0.01)),
         [k for k in range(20) if k != 6]),
        ("ped_c", "human.pedestrian.adult", [0.7, 0.6, 1.8], straight(615.0, 1225.0, math.radians(-100), 1.4), range(3, 16)),
        ("bike_d", "vehicle.bicycle", [0.6, 1.8, 1.5], straight(590.0, 1190.0, math.radians(120), 3.0, 1.0), range(20)),
        ("cone_e", "movable_object.trafficcone", [0.4, 0.4, 0.9], standing(612.0, 1203.0, 0.3), range(20)),
        ("far_f", "vehicle.car", [1.8, 4.4, 1.5], standing(780.0, 1290.0, 1.0), range(20)),
    ]),
    ("scene-0553", "boston-seaport", "2018-08-01", 18, 1533151603547590, [
        ("car_g", "vehicle.car", [2.0, 4.9, 1.7], straight(1000.0, 700.0, math.radians(-45), 12.0, -1.2), range(18)),
        ("ped_h", "human.pedestrian.adult", [0.6, 0.6, 1.7], standing(1010.0, 690.0, 2.0), range(18)),
    ]),
    ("scene-0103", "singapore-onenorth", "2018-08-01", 20, 1533151061547455, [
        ("car_i", "vehicle.car", [1.9, 4.5, 1.5], circle(700.0, 1300.0, 15.0, math.radians(-90), 5.0 / 15.0), range(20)),
        ("car_j", "vehicle.car", [1.9, 4.7, 1.6], straight(680.0, 1270.0, math.radians(10), 8.0), range(20)),
    ]),
]

# Prediction-challenge targets: scene -> [(agent, sample index)]
TARGETS = {
    "scene-0061": [("car_a", 4), ("car_a", 0), ("car_a", 8), ("truck_b", 7), ("truck_b", 10),
                   ("ped_c", 5), ("bike_d", 12)],
    "scene-0553": [("car_g", 5), ("ped_h", 6)],
    "scene-0103": [("car_i", 4), ("car_j", 6)],
}


def sample_times(first: int, n: int):
    return [first + 500000 * k + JITTER_US[k] for k in range(n)]


def write_json(path: str, obj) -> None:
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as f:
        json.dump(obj, f, indent=1)
        f.write("\n")


def png_1x1(path: str) -> None:
    """A 1x1 8-bit grey PNG (the map table's raster masks only have to exist)."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    raw = chunk(b"IHDR", struct.pack(">IIBBBBB", 1, 1, 8, 0, 0, 0, 0))
    raw += chunk(b"IDAT", zlib.compress(b"\x00\xff")) + chunk(b"IEND", b"")
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n" + raw)


AGENTS = {}


def tables():
    category = [{"token": tok("category", n), "name": n, "description": d} for n, d in CATEGORIES]
    cat_token = {n: tok("category", n) for n, _ in CATEGORIES}
    attribute = [{"token": tok("attribute", n), "name": n, "description": d} for n, d in ATTRIBUTES.items()]
    visibility = [{"token": str(i + 1), "level": lvl, "description": "visibility of whole object is between %s %%" % lvl[1:]}
                  for i, lvl in enumerate(["v0-40", "v40-60", "v60-80", "v80-100"])]
    log, scene, sample, instance, annotation = [], [], [], [], []
    for name, location, date, n, first, agents in SCENES:
        log_token = tok("log", name)
        log.append({"token": log_token, "logfile": "n015-%s-11-58-50+0800" % date, "vehicle": "n015",
                    "date_captured": date, "location": location})
        scene_token = tok("scene", name)
        times = sample_times(first, n)
        s_tokens = [tok("sample", name, k) for k in range(n)]
        for k in range(n):
            sample.append({"token": s_tokens[k], "timestamp": times[k],
                           "prev": s_tokens[k - 1] if k > 0 else "",
                           "next": s_tokens[k + 1] if k + 1 < n else "",
                           "scene_token": scene_token})
        scene.append({"token": scene_token, "log_token": log_token, "nbr_samples": n,
                      "first_sample_token": s_tokens[0], "last_sample_token": s_tokens[-1],
                      "name": name, "description": "hand-built fixture scene for nest-data"})
        for agent, cat, size, motion, indices in agents:
            indices = list(indices)
            inst_token = tok("instance", name, agent)
            motion(0.0)
            AGENTS[inst_token] = {"scene": name, "agent": agent, "category": cat, "motion": motion.kind}
            a_tokens = [tok("sample_annotation", name, agent, k) for k in indices]
            instance.append({"token": inst_token, "category_token": cat_token[cat],
                             "nbr_annotations": len(indices), "first_annotation_token": a_tokens[0],
                             "last_annotation_token": a_tokens[-1]})
            attr = {"vehicle": "vehicle.moving", "human": "pedestrian.moving"}.get(cat.split(".")[0])
            if cat == "vehicle.bicycle":
                attr = "cycle.with_rider"
            for j, k in enumerate(indices):
                t = (times[k] - times[0]) / 1e6
                m = motion(t)
                x, y, yaw = m[0], m[1], m[2]
                pitch, roll = (m[3], m[4]) if len(m) > 3 else (0.0, 0.0)
                annotation.append({
                    "token": a_tokens[j], "sample_token": s_tokens[k], "instance_token": inst_token,
                    "visibility_token": str(1 + (j % 4)),
                    "attribute_tokens": [tok("attribute", attr)] if attr else [],
                    "translation": [round(x, 6), round(y, 6), round(1.0 + 0.01 * j, 6)],
                    "size": size, "rotation": [round(c, 12) for c in quaternion(yaw, pitch, roll)],
                    "prev": a_tokens[j - 1] if j > 0 else "",
                    "next": a_tokens[j + 1] if j + 1 < len(indices) else "",
                    "num_lidar_pts": 10 + j, "num_radar_pts": j % 3,
                })
    # Genuine files are not sorted by scene or instance; neither is this one.
    annotation.sort(key=lambda r: r["token"])
    maps = []
    for location in sorted({s[1] for s in SCENES}):
        map_token = tok("map", location)
        maps.append({"category": "semantic_prior", "token": map_token, "filename": "maps/%s.png" % map_token,
                     "log_tokens": [tok("log", s[0]) for s in SCENES if s[1] == location]})
    return {"category": category, "attribute": attribute, "visibility": visibility, "instance": instance,
            "sensor": [], "calibrated_sensor": [], "ego_pose": [], "log": log, "scene": scene,
            "sample": sample, "sample_data": [], "sample_annotation": annotation, "map": maps}


# ---------------------------------------------------------------------------------------------
# Map expansion

def dubins_end(start, shape, radius, lengths):
    """End pose of a three-segment arcline path (for the end_pose field; not read by anyone)."""
    x, y, h = start
    for letter, s in zip(shape, lengths):
        k = {"L": 1.0, "S": 0.0, "R": -1.0}[letter] / radius
        if k == 0.0:
            x, y = x + s * math.cos(h), y + s * math.sin(h)
        else:
            x += (math.sin(h + k * s) - math.sin(h)) / k
            y -= (math.cos(h + k * s) - math.cos(h)) / k
            h += k * s
    return [x, y, math.atan2(math.sin(h), math.cos(h))]


def arcline(start, shape, radius, lengths):
    return {"start_pose": list(start), "end_pose": dubins_end(start, shape, radius, lengths),
            "shape": shape, "radius": radius, "segment_length": list(lengths)}


def map_expansion():
    h30 = math.radians(30)
    u = (math.cos(h30), math.sin(h30))
    n = (-u[1], u[0])  # left of car_a's line
    main_start = (600.0 - 20.0 * u[0], 1200.0 - 20.0 * u[1], h30)
    main = [arcline(main_start, "LSR", 999.999, [0.25, 110.0, 0.25])]
    c_left = [arcline(tuple(main[0]["end_pose"]), "LSL", 12.0, [math.pi / 4 * 12.0, 4.0, math.pi / 4 * 12.0])]
    after0 = arcline(tuple(c_left[0]["end_pose"]), "RSR", 60.0, [8.0, 20.0, 8.0])
    after = [after0, arcline(tuple(after0["end_pose"]), "LSR", 999.999, [0.1, 30.0, 0.1])]
    c_rlr = [arcline((602.0, 1112.0, math.radians(-70)), "RLR", 9.0, [4.0, 0.4, 4.0])]
    zero = [arcline((650.0, 1280.0, math.radians(10)), "RSL", 25.0, [0.0, 15.0, 0.0])]
    # car_a at sample 8 is ~40 m along its line: a lane 45 m to its left from 60 m to 25 m
    # behind it lies outside the [-20, 80] x [-50, 50] box but inside a 60 m disc; one 55 m to
    # its right ahead of it likewise.
    p8 = (600.0 + 40.0 * u[0], 1200.0 + 40.0 * u[1])
    behind = [arcline((p8[0] - 60.0 * u[0] + 45.0 * n[0], p8[1] - 60.0 * u[1] + 45.0 * n[1], h30),
                      "LSR", 999.999, [0.1, 35.0, 0.1])]
    side = [arcline((p8[0] - 55.0 * n[0], p8[1] - 55.0 * n[1], h30), "RSL", 999.999, [0.1, 30.0, 0.1])]
    far = [arcline((1300.0, 1800.0, 0.0), "LSR", 999.999, [0.5, 40.0, 0.5])]
    # scene-0103: car_i turns left around (700, 1300) at 15 m; a connector follows it.
    c_turn = [arcline((700.0, 1285.0, 0.0), "LSL", 15.0, [math.pi / 2 * 15.0, 0.0, 0.0])]
    lanes = {"lane_main": main, "lane_after": after, "lane_zero": zero, "lane_behind": behind,
             "lane_side": side, "lane_far": far, "lane_noarc": None}
    connectors = {"connector_left": c_left, "connector_rlr": c_rlr, "connector_turn": c_turn}
    outgoing = {"lane_main": ["connector_left"], "connector_left": ["lane_after"], "lane_after": [],
                "connector_rlr": [], "lane_zero": [], "lane_behind": [], "lane_side": [], "lane_far": [],
                "connector_turn": [], "lane_noarc": []}

    node, polygon, line, lane_recs, connector_recs, arc = [], [], [], [], [], {}

    def add_polygon(name, paths):
        # A rough quadrilateral around the lane's start and end (the devkit needs the reference).
        if paths:
            a, b = paths[0]["start_pose"], paths[-1]["end_pose"]
        else:
            a, b = (900.0, 900.0, 0.0), (910.0, 900.0, 0.0)
        corners = []
        for p, side_sign in ((a, 1), (b, 1), (b, -1), (a, -1)):
            nx, ny = -math.sin(p[2]), math.cos(p[2])
            corners.append((p[0] + side_sign * 1.75 * nx, p[1] + side_sign * 1.75 * ny))
        tokens = []
        for i, (x, y) in enumerate(corners):
            t = tok("node", name, i)
            node.append({"token": t, "x": round(x, 6), "y": round(y, 6)})
            tokens.append(t)
        ptoken = tok("polygon", name)
        polygon.append({"token": ptoken, "exterior_node_tokens": tokens, "holes": []})
        return tokens, ptoken

    for name, paths in lanes.items():
        nodes, ptoken = add_polygon(name, paths)
        edges = []
        for i, pair in enumerate(((nodes[3], nodes[0]), (nodes[1], nodes[2]))):
            ltoken = tok("line", name, i)
            line.append({"token": ltoken, "node_tokens": list(pair)})
            edges.append(ltoken)
        lane_recs.append({"token": name, "polygon_token": ptoken, "lane_type": "CAR",
                          "from_edge_line_token": edges[0], "to_edge_line_token": edges[1],
                          "left_lane_divider_segments": [{"node_token": nodes[0], "segment_type": "DOUBLE_DASHED_WHITE"},
                                                         {"node_token": nodes[1], "segment_type": "DOUBLE_DASHED_WHITE"}],
                          "right_lane_divider_segments": []})
        if paths is not None:
            arc[name] = paths
    for name, paths in connectors.items():
        _, ptoken = add_polygon(name, paths)
        connector_recs.append({"token": name, "polygon_token": ptoken})
        arc[name] = paths
    connectivity = {k: {"incoming": sorted(a for a, outs in outgoing.items() if k in outs), "outgoing": v}
                    for k, v in outgoing.items()}
    return {
        "version": "1.3",
        "canvas_edge": [1585.6, 2025.0],
        "polygon": polygon, "line": line, "node": node,
        "drivable_area": [], "road_segment": [], "road_block": [], "lane": lane_recs,
        "ped_crossing": [], "walkway": [], "stop_line": [], "carpark_area": [],
        "road_divider": [], "lane_divider": [], "traffic_light": [],
        "lane_connector": connector_recs, "arcline_path_3": arc, "connectivity": connectivity,
    }


def prediction_scenes():
    out = {}
    for name, _, _, _, _, _ in SCENES:
        out[name] = ["%s_%s" % (tok("instance", name, agent), tok("sample", name, k)) for agent, k in TARGETS[name]]
    out["scene-0796"] = ["%s_%s" % (tok("instance", "scene-0796", "x"), tok("sample", "scene-0796", 3))]
    return out


def main() -> None:
    t = tables()
    for name, records in t.items():
        write_json(os.path.join(ROOT, VERSION, name + ".json"), records)
    for m in t["map"]:
        png_1x1(os.path.join(ROOT, m["filename"]))
    write_json(os.path.join(ROOT, "maps", "expansion", "singapore-onenorth.json"), map_expansion())
    write_json(os.path.join(ROOT, "maps", "prediction", "prediction_scenes.json"), prediction_scenes())
    write_json(os.path.join(ROOT, "fixture.json"), AGENTS)
    print("wrote", os.path.normpath(ROOT), {k: len(v) for k, v in t.items()})


if __name__ == "__main__":
    main()
