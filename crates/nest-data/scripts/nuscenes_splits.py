#!/usr/bin/env python3
"""Writes data/nuscenes/splits.json: the scene names of the nuScenes splits that the
prediction challenge is defined on, taken from the nuScenes devkit itself.

The prediction challenge's split file `maps/prediction/prediction_scenes.json` maps scene names to
"instance_sample" tokens; which scene belongs to which split is hard-coded in the devkit
(`nuscenes/utils/splits.py`, `create_splits_scenes()`), and
`nuscenes/eval/prediction/splits.py`, `get_prediction_challenge_split()`, cuts it as
  train      = train[200:]      (NUM_IN_TRAIN_VAL = 200)
  train_val  = train[:200]
  val        = val
  mini_train / mini_val = the v1.0-mini lists.
This script stores the lists (in the devkit's order, which is also the order of the tokens the
devkit returns) so that nest-data can select a split without Python.

  python3 -m venv /tmp/nusc && /tmp/nusc/bin/pip install nuscenes-devkit==1.2.0
  /tmp/nusc/bin/python crates/nest-data/scripts/nuscenes_splits.py
"""

import json
import os
from importlib.metadata import version

from nuscenes.eval.prediction.splits import NUM_IN_TRAIN_VAL
from nuscenes.utils.splits import create_splits_scenes

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "..", "data", "nuscenes", "splits.json")


def main() -> None:
    scenes = create_splits_scenes()
    out = {
        "source": "nuscenes-devkit %s, nuscenes/utils/splits.py create_splits_scenes() "
                  "(Apache License 2.0); cut as in nuscenes/eval/prediction/splits.py" % version("nuscenes-devkit"),
        "num_in_train_val": NUM_IN_TRAIN_VAL,
        "train": scenes["train"],
        "val": scenes["val"],
        "mini_train": scenes["mini_train"],
        "mini_val": scenes["mini_val"],
    }
    os.makedirs(os.path.dirname(OUT), exist_ok=True)
    with open(OUT, "w") as f:
        json.dump(out, f, indent=0)
        f.write("\n")
    print("wrote", OUT, {k: len(v) for k, v in out.items() if isinstance(v, list)})


if __name__ == "__main__":
    main()
