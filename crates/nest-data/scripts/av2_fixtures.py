#!/usr/bin/env python3
"""Small Argoverse 2 scenario tables for the adapter's tests, written with pyarrow (the writer
of the released files) in the release schema (argoverse/av2-api,
src/av2/datasets/motion_forecasting/scenario_serialization.py), Snappy compression:

- `variant_int_ids.parquet`: integer `track_id`, int32 `timestep`, category names in a
  `track_category` column, float32 positions, rows out of time order: must load.
- one file per defect, each must be rejected with an error naming the row and the column:
  `missing_heading.parquet` (no `heading` column), `null_position.parquet` (a null
  `position_x` in row 3), `duplicate_step.parquet` (track "1" twice at step 1, rows 2 and 3),
  `unknown_type.parquet` (object_type "spaceship" in row 4), `negative_step.parquet`
  (timestep -1 in row 2), `focal_mismatch.parquet` (focal_track_id "2", but track "1" has
  category 3).

Requirements:  pip install pyarrow
Run from the crate directory:  python3 scripts/av2_fixtures.py
Writes tests/fixtures/av2/*.parquet.
"""
import pathlib

import pyarrow as pa
import pyarrow.parquet as pq

OUT = pathlib.Path(__file__).resolve().parent.parent / "tests" / "fixtures" / "av2"


def release_rows():
    """Two tracks of 3 steps: "1" the focal vehicle along +x at 10 m/s, "2" a pedestrian."""
    rows = []
    for tid, otype, cat in (("1", "vehicle", 3), ("2", "pedestrian", 1)):
        for t in range(3):
            rows.append(
                {
                    "observed": t < 2,
                    "track_id": tid,
                    "object_type": otype,
                    "object_category": cat,
                    "timestep": t,
                    "position_x": 100.0 + 1.0 * t if tid == "1" else 90.0,
                    "position_y": 50.0 if tid == "1" else 52.0 + 0.1 * t,
                    "heading": 0.0 if tid == "1" else 1.5707963267948966,
                    "velocity_x": 10.0 if tid == "1" else 0.0,
                    "velocity_y": 0.0 if tid == "1" else 1.0,
                    "scenario_id": "fixture",
                    "start_timestamp": 0,
                    "end_timestamp": 200000000,
                    "num_timestamps": 3,
                    "focal_track_id": "1",
                    "city": "nowhere",
                }
            )
    return rows


def write(name, rows, schema=None):
    table = pa.Table.from_pylist(rows, schema=schema)
    pq.write_table(table, OUT / name, compression="snappy")


def main():
    OUT.mkdir(parents=True, exist_ok=True)

    rows = release_rows()
    variant = []
    for r in reversed(rows):
        v = dict(r)
        v["track_id"] = int(r["track_id"])
        v["track_category"] = {3: "FOCAL_TRACK", 1: "UNSCORED_TRACK"}[v.pop("object_category")]
        variant.append(v)
    schema = pa.schema(
        [
            ("observed", pa.bool_()),
            ("track_id", pa.int64()),
            ("object_type", pa.string()),
            ("track_category", pa.string()),
            ("timestep", pa.int32()),
            ("position_x", pa.float32()),
            ("position_y", pa.float32()),
            ("heading", pa.float64()),
            ("velocity_x", pa.float64()),
            ("velocity_y", pa.float64()),
            ("scenario_id", pa.string()),
            ("start_timestamp", pa.int64()),
            ("end_timestamp", pa.int64()),
            ("num_timestamps", pa.int64()),
            ("focal_track_id", pa.string()),
            ("city", pa.string()),
        ]
    )
    write("variant_int_ids.parquet", variant, schema)

    rows = release_rows()
    for r in rows:
        del r["heading"]
    write("missing_heading.parquet", rows)

    rows = release_rows()
    rows[2]["position_x"] = None
    write("null_position.parquet", rows)

    rows = release_rows()
    rows[2]["timestep"] = 1
    write("duplicate_step.parquet", rows)

    rows = release_rows()
    rows[3]["object_type"] = "spaceship"
    write("unknown_type.parquet", rows)

    rows = release_rows()
    rows[1]["timestep"] = -1
    write("negative_step.parquet", rows)

    rows = release_rows()
    for r in rows:
        r["focal_track_id"] = "2"
    write("focal_mismatch.parquet", rows)


if __name__ == "__main__":
    main()
