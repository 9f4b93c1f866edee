#!/usr/bin/env python3
"""Constant-velocity ADE/FDE on the eth test scene, as read (rows 0.4 s apart, as the literature
and crowdspec do) and resampled to the original 0.4 s annotation grid (every 6th video frame).

The Social-GAN file `biwi_eth.txt` holds the original annotation (frames 780, 786, 792, ...)
linearly resampled at every 10th frame, so its rows are about 0.667 s apart (see the data
chapter). Resampling it at every 6th frame recovers an approximation of the original grid
(linear interpolation of a linear interpolation). Windows follow crowdspec's loader: 20
consecutive frames of the scene's frame list, the pedestrians present in all 20, a window
counting when at least 2 are. Velocities are backward differences.

    python3 book/scripts/eth_true_timing.py ../shared/data
"""
import collections
import math
import sys


def windows(tracks, frames):
    out = []
    for i in range(len(frames) - 19):
        fs = frames[i : i + 20]
        peds = [p for p, t in tracks.items() if all(f in t for f in fs)]
        if len(peds) >= 2:
            out.extend([tracks[p][f] for f in fs] for p in peds)
    return out


def cv_errors(ws):
    ade = fde = 0.0
    for w in ws:
        vx, vy = w[7][0] - w[6][0], w[7][1] - w[6][1]
        e = [
            math.hypot(w[7][0] + vx * (k + 1) - w[8 + k][0], w[7][1] + vy * (k + 1) - w[8 + k][1])
            for k in range(12)
        ]
        ade += sum(e) / 12
        fde += e[-1]
    return len(ws), ade / len(ws), fde / len(ws)


def resample(track, step):
    fs = sorted(track)
    out = {}
    g = fs[0] + (-fs[0]) % step
    j = 0
    while g <= fs[-1]:
        while j + 1 < len(fs) and fs[j + 1] < g:
            j += 1
        if g == fs[j]:
            out[g] = track[g]
        elif j + 1 < len(fs) and fs[j + 1] - fs[j] == 10:  # no interpolation across gaps
            a = (g - fs[j]) / 10
            (x0, y0), (x1, y1) = track[fs[j]], track[fs[j + 1]]
            out[g] = (x0 + a * (x1 - x0), y0 + a * (y1 - y0))
        g += step
    return out


def main():
    data = sys.argv[1] if len(sys.argv) > 1 else "../shared/data"
    tracks = collections.defaultdict(dict)
    with open(f"{data}/ethucy/eth/test/biwi_eth.txt") as f:
        for line in f:
            fr, p, x, y = line.split()
            tracks[int(float(p))][int(float(fr))] = (float(x), float(y))
    frames = sorted({f for t in tracks.values() for f in t})
    print("as read (0.4 s per row):      n %d, ADE %.3f, FDE %.3f" % cv_errors(windows(tracks, frames)))
    rs = {p: resample(t, 6) for p, t in tracks.items()}
    frames6 = sorted({f for t in rs.values() for f in t})
    print("resampled to the 0.4 s grid:  n %d, ADE %.3f, FDE %.3f" % cv_errors(windows(rs, frames6)))


if __name__ == "__main__":
    main()
