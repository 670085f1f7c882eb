#!/usr/bin/env python3
"""Small analyses of motion performance JSON files (common/motion/performance.h's format).

  performance_tools.py mean OUT.json IN1.json IN2.json ...
      Per-frame mean of the pose, translation and 52 weights of several solves of one clip
      (what averaging, e.g., regressors trained with other seeds would give). A frame lost in
      any input is lost in the output.
  performance_tools.py jaw-bins TRUTH.json LABELS.json SOLVED.json [--held_out_every=10]
      jawOpen MAE and bias of LABELS (e.g. the landmark solver's solve) and SOLVED (e.g. the
      regressor's) against TRUTH (motion_eval make-clip's truth.json), binned by the true
      jawOpen, on the training frames (frame i with i % N != N / 2, as motion_eval compare's
      --held_out_every), and the mean |SOLVED - LABELS| there.
"""
import json
import sys


def load(path):
    with open(path) as f:
        return json.load(f)


def mean(out, inputs):
    docs = [load(p) for p in inputs]
    base = docs[0]
    for i, frame in enumerate(base["frames"]):
        frames = [d["frames"][i] for d in docs]
        if not all(f["face_found"] for f in frames):
            base["frames"][i] = {"time_s": frame["time_s"], "face_found": False}
            continue
        n = len(frames)
        for k in ("pitch_deg", "yaw_deg", "roll_deg"):
            frame[k] = sum(f[k] for f in frames) / n
        frame["translation_m"] = [sum(f["translation_m"][j] for f in frames) / n for j in range(3)]
        frame["weights"] = [sum(f["weights"][j] for f in frames) / n
                            for j in range(len(frame["weights"]))]
    with open(out, "w") as f:
        json.dump(base, f, indent=1)


def jaw_bins(truth_path, labels_path, solved_path, held_out_every):
    truth, labels, solved = load(truth_path), load(labels_path), load(solved_path)
    jaw = solved["shape_names"].index("jawOpen")
    rows = []
    for i, (t, l, s) in enumerate(zip(truth["frames"], labels["frames"], solved["frames"])):
        if held_out_every > 0 and i % held_out_every == held_out_every // 2:
            continue
        if l["face_found"] and s["face_found"]:
            rows.append((t["weights"][jaw], l["weights"][jaw], s["weights"][jaw]))
    print("training frames: %d; mean |solved - labels| jawOpen %.4f" % (
        len(rows), sum(abs(s - l) for _, l, s in rows) / max(1, len(rows))))
    for lo, hi in ((0, 0.1), (0.1, 0.5), (0.5, 1.01)):
        sel = [r for r in rows if lo <= r[0] < hi]
        if not sel:
            continue
        n = len(sel)
        print("true jawOpen [%.1f, %.1f): %3d frames; labels MAE %.4f (bias %+.4f); "
              "solved MAE %.4f (bias %+.4f)" % (
                  lo, min(hi, 1.0), n, sum(abs(l - t) for t, l, _ in sel) / n,
                  sum(l - t for t, l, _ in sel) / n, sum(abs(s - t) for t, _, s in sel) / n,
                  sum(s - t for t, _, s in sel) / n))


def main(argv):
    if len(argv) >= 4 and argv[1] == "mean":
        mean(argv[2], argv[3:])
        return 0
    if len(argv) >= 5 and argv[1] == "jaw-bins":
        every = 10
        for a in argv[5:]:
            if a.startswith("--held_out_every="):
                every = int(a.split("=", 1)[1])
        jaw_bins(argv[2], argv[3], argv[4], every)
        return 0
    sys.stderr.write(__doc__)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv))
