#!/usr/bin/python3
"""Where a recorded rollout's motion lies in frequency (docs/training.md, round 5).

  heft eval --policy CKPT --robot g1 --motions LIB --record --out RUN
  /usr/bin/python3 docs/results/ab_ar/spectrum.py RUN

Reads RUN/recorded_rollouts.csv (50 Hz control frames) and prints, averaged
over the rollouts of 60 frames or more: the root's mean body-frame angular
speed (from the recorded quaternions), the share of the root angular
velocity's power above 5 Hz, the share of the joint velocities' power above
5 Hz, and the mean |q''| (a mean of per-rollout means over the rollouts of
60 frames or more: not heft eval's frame-weighted joint_acc_radps2). The reference's own joints (heft motion export
LIB --clip NAME --out clip.npz) put 1.3% of their joint-velocity power
above 5 Hz on the slow walks of seed 1005.
"""
import csv
import sys

import numpy as np

FPS = 50.0


def quat_mul(a, b):
    w1, x1, y1, z1 = a.T
    w2, x2, y2, z2 = b.T
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], 1)


def high_share(x):
    f = np.fft.rfftfreq(len(x), 1 / FPS)
    p = (np.abs(np.fft.rfft(x - x.mean(0), axis=0)) ** 2).sum(1)
    return p[f > 5].sum() / p.sum()


def main(run):
    rows = list(csv.DictReader(open(run + "/recorded_rollouts.csv")))
    by = {}
    for r in rows:
        by.setdefault(r["rollout"], []).append(r)
    speed, root_high, joint_high, acc = [], [], [], []
    for frames in by.values():
        if len(frames) < 60:
            continue
        q = np.array([[float(r[k]) for k in ("root_qw", "root_qx", "root_qy", "root_qz")] for r in frames])
        d = quat_mul(q[:-1] * np.array([1, -1, -1, -1]), q[1:])
        w = 2 * d[:, 1:] * np.sign(d[:, :1]) * FPS
        speed.append(np.linalg.norm(w, axis=1).mean())
        root_high.append(high_share(w))
        nj = sum(1 for k in frames[0] if k.startswith("j") and k[1:].isdigit())
        j = np.array([[float(r["j%d" % i]) for i in range(nj)] for r in frames])
        v = np.diff(j, axis=0) * FPS
        joint_high.append(high_share(v))
        acc.append(np.abs(np.diff(v, axis=0) * FPS).mean())
    print("rollouts %d  root |w| %.2f rad/s  root w above 5 Hz %.2f  joint velocity above 5 Hz %.2f  "
          "mean |q''| %.1f rad/s^2" % (len(speed), np.mean(speed), np.mean(root_high), np.mean(joint_high),
                                       np.mean(acc)))


if __name__ == "__main__":
    main(sys.argv[1])
