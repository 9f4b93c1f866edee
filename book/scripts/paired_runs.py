#!/usr/bin/env python3
"""Compare two `crowdspec check --out` folders of the same scenario file run by run.

Runs are paired by (scenario, run index); with the same seeds they are the same draws. For each
cell it prints how many runs keep their path to 1e-9 m, and how the collision outcome moved:
`(old, new)` pairs, a new collision split by what the old run was (a success, a pass closer
than 0.2 m at the sampled instants, or neither). It also prints, over all cells, the old sampled
minimum distance of the runs that collide only in the new folder, and how many runs changed
their study-style success.

    python3 book/scripts/paired_runs.py OLD_OUT NEW_OUT
"""
import glob
import json
import statistics
import sys


def load(folder):
    runs = {}
    for path in glob.glob(folder + "/runs/*.jsonl"):
        for line in open(path):
            r = json.loads(line)
            runs[(r["scenario"], r["run"])] = r
    return runs


def main(old_dir, new_dir):
    old, new = load(old_dir), load(new_dir)
    newly = []
    success_changed = sum(
        old[k]["metrics"]["success"] != new[k]["metrics"]["success"] for k in old if k in new
    )
    for cell in sorted({k[0] for k in old}):
        keys = [k for k in old if k[0] == cell and k in new]
        moves = {}
        same_path = 0
        for k in keys:
            a, b = old[k]["metrics"], new[k]["metrics"]
            same_path += abs(a["path_length_m"] - b["path_length_m"]) < 1e-9
            key = (a["collision"], b["collision"])
            if key == (False, True):
                d = a["min_distance_m"]
                if d is not None:
                    newly.append(d)
                if a["success"]:
                    key += ("old success",)
                elif d is not None and d < 0.2:
                    key += ("old min distance < 0.2 m",)
                else:
                    key += ("old min distance >= 0.2 m",)
            if key != (False, False):
                moves[key] = moves.get(key, 0) + 1
        print(f"{cell}: {len(keys)} runs, {same_path} with the same path; "
              + ", ".join(f"{k}: {v}" for k, v in sorted(moves.items(), key=str)))
    print(f"runs whose success changed: {success_changed} of {sum(k in new for k in old)}")
    if newly:
        print(f"new collisions {len(newly)}: old sampled min distance median "
              f"{statistics.median(newly):.3f} m, largest {max(newly):.3f} m")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
