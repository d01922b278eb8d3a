#!/usr/bin/env python3
"""Independent reference for the ETH/UCY windows: a NumPy transcription of the window loop of
Social-GAN's `TrajectoryDataset.__init__` (agrimgupta92/sgan, sgan/data/trajectories.py;
obs_len=8, pred_len=12, skip=1, min_ped=1, delim='\\t'), counting per file the kept sequences
(num_peds_considered > min_ped) and the pedestrians considered in them (the targets).

Run from the crate directory:  python3 scripts/sgan_windows.py
Writes tests/golden/eth_ucy_windows.json, which the Rust tests compare against.
"""
import json
import math
import pathlib

import numpy as np

OBS_LEN, PRED_LEN, SKIP, MIN_PED = 8, 12, 1, 1
SEQ_LEN = OBS_LEN + PRED_LEN


def count(path):
    data = np.loadtxt(path, delimiter="\t")
    frames = np.unique(data[:, 0]).tolist()
    frame_data = [data[frame == data[:, 0], :] for frame in frames]
    num_sequences = int(math.ceil((len(frames) - SEQ_LEN + 1) / SKIP))
    kept, targets = 0, 0
    for idx in range(0, num_sequences * SKIP + 1, SKIP):
        curr_seq_data = np.concatenate(frame_data[idx:idx + SEQ_LEN], axis=0)
        peds_in_curr_seq = np.unique(curr_seq_data[:, 1])
        num_peds_considered = 0
        for ped_id in peds_in_curr_seq:
            curr_ped_seq = curr_seq_data[curr_seq_data[:, 1] == ped_id, :]
            curr_ped_seq = np.around(curr_ped_seq, decimals=4)
            pad_front = frames.index(curr_ped_seq[0, 0]) - idx
            pad_end = frames.index(curr_ped_seq[-1, 0]) - idx + 1
            if pad_end - pad_front != SEQ_LEN:
                continue
            num_peds_considered += 1
        if num_peds_considered > MIN_PED:
            kept += 1
            targets += num_peds_considered
    return {"windows": kept, "targets": targets, "rows": int(len(data)),
            "pedestrians": int(len(np.unique(data[:, 1])))}


def main():
    root = pathlib.Path(__file__).resolve().parent.parent
    files = sorted((root / "data" / "eth_ucy").glob("*.txt"))
    out = {f.name: count(f) for f in files}
    path = root / "tests" / "golden" / "eth_ucy_windows.json"
    path.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    print(f"wrote {path}: {len(out)} files")


if __name__ == "__main__":
    main()
