#!/usr/bin/python3
"""How much of dlib's disagreement with the rig's markers a detector model could explain.

Reads two `motion_eval direct --out_dir=DIR` folders (truth.json and truth_residuals.json:
per render, detected minus the true plain markers, / inter-ocular distance), fits per
landmark and image axis a ridge regression of the residual on features of the true
parameters on the first folder and reports the RMS left on the second (held out), for:
  zero   a constant per landmark
  base   + jawOpen, yaw, pitch, roll, jawOpen*yaw, yaw^2 (what a calibration linear in
         jawOpen, riding with the head, can express)
  mouth  + the mouth and jaw weights and their products with yaw
  all    + all 52 weights
Usage: scripts/detector_residuals.py TRAIN_DIR TEST_DIR [--ridge 1.0]
(Debian's /usr/bin/python3 with python3-numpy, which python3-torch pulls in.)
"""
import argparse
import json

import numpy as np


def load(folder):
    truth = json.load(open(folder + "/truth.json"))
    residuals = json.load(open(folder + "/truth_residuals.json"))
    names = truth["shape_names"]
    params, ys = [], []
    for frame, res in zip(truth["frames"], residuals):
        if res is None:  # no face detected
            continue
        params.append((np.array(frame["weights"]), frame["yaw_deg"], frame["pitch_deg"],
                       frame["roll_deg"]))
        ys.append(np.array(res).reshape(-1))
    return names, params, np.array(ys)


def features(params, kind, jaw, mouth):
    rows = []
    for w, yaw, pitch, roll in params:
        y, p, r = yaw / 40.0, pitch / 10.0, roll / 10.0
        f = [1.0]
        if kind != "zero":
            f += [w[jaw], y, p, r, w[jaw] * y, y * y]
        if kind == "mouth":
            f += list(w[mouth]) + list(w[mouth] * y)
        if kind == "all":
            f += list(w) + list(w[mouth] * y)
        rows.append(f)
    return np.array(rows)


def columns(landmarks):
    return np.array([[2 * l, 2 * l + 1] for l in landmarks]).reshape(-1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("train")
    ap.add_argument("test")
    ap.add_argument("--ridge", type=float, default=1.0)
    a = ap.parse_args()
    names, train_p, train_y = load(a.train)
    _, test_p, test_y = load(a.test)
    jaw = names.index("jawOpen")
    mouth = [i for i, n in enumerate(names) if n.startswith("mouth") or n.startswith("jaw")]
    groups = {"jaw line + lips (0-16, 48-67)": columns(list(range(17)) + list(range(48, 68))),
              "lips (48-67)": columns(range(48, 68)),
              "chin (4-12)": columns(range(4, 13)),
              "eyes (36-47)": columns(range(36, 48))}
    print(f"renders: {len(train_y)} fitted, {len(test_y)} held out; ridge {a.ridge}")
    print("model  features  " + "  ".join(f"{g}" for g in groups) + "   (held-out RMS / IOD)")
    for kind in ["zero", "base", "mouth", "all"]:
        A = features(train_p, kind, jaw, mouth)
        B = features(test_p, kind, jaw, mouth)
        W = np.linalg.solve(A.T @ A + a.ridge * np.eye(A.shape[1]), A.T @ train_y)
        left = test_y - B @ W
        cells = "  ".join(f"{np.sqrt((left[:, c] ** 2).mean()):.4f}".ljust(len(g))
                          for g, c in groups.items())
        print(f"{kind:6s} {A.shape[1]:8d}  {cells}")


if __name__ == "__main__":
    main()
