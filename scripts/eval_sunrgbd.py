#!/usr/bin/env python3
"""Object distances from MARS's depth path against SUN RGB-D's labelled 3-D boxes.

Usage: scripts/eval_sunrgbd.py [SUNRGBD_TRAINVAL_DIR] [--mars target/release/mars]

For every labelled frame (image/NNNNNN.jpg, depth/NNNNNN.mat, calib/, label/):
renders the frame's point cloud into a depth map with the frame's intrinsics,
feeds the labelled 2-D boxes as precomputed detections, runs `mars analyze`
with that depth map, and compares each object's distance (median range of its
visible surface) and floor position with the distance of its labelled 3-D box
centre from the camera. Needs numpy, scipy and pillow (for example in
models/.work/venv). Prints a table and the median errors in metres.
"""

import argparse
import json
import pathlib
import subprocess
import sys
import tempfile

import numpy as np
import scipy.io
from PIL import Image


def render(points, rtilt, k, w, h):
    # Upright depth coordinates (x right, y forward, z up) -> camera (x right, y down, z forward).
    p = points[:, :3] @ rtilt  # rtilt.T applied to column vectors
    cam = np.stack([p[:, 0], -p[:, 2], p[:, 1]], axis=1)
    z = cam[:, 2]
    keep = z > 0.1
    cam, z = cam[keep], z[keep]
    u = np.round(k[0, 0] * cam[:, 0] / z + k[0, 2]).astype(int)
    v = np.round(k[1, 1] * cam[:, 1] / z + k[1, 2]).astype(int)
    ok = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    depth = np.full((h, w), np.inf, dtype=np.float32)
    np.minimum.at(depth, (v[ok], u[ok]), z[ok].astype(np.float32))
    depth[~np.isfinite(depth)] = 0.0
    return depth


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir", nargs="?", default="../shared/data/sunrgbd/sunrgbd_trainval")
    ap.add_argument("--mars", default="target/release/mars")
    a = ap.parse_args()
    root = pathlib.Path(a.dir)
    if not root.is_dir():
        sys.exit(f"SKIPPED: {root} not present")
    errors, floor_errors = [], []
    print("| frame | object | labelled distance m | MARS distance m | error m |")
    print("|---|---|---|---|---|")
    for img_path in sorted((root / "image").glob("*.jpg")):
        n = img_path.stem
        calib = (root / "calib" / f"{n}.txt").read_text().split("\n")
        rtilt = np.array([float(x) for x in calib[0].split()]).reshape(3, 3, order="F")
        k = np.array([float(x) for x in calib[1].split()]).reshape(3, 3, order="F")
        w, h = Image.open(img_path).size
        pts = scipy.io.loadmat(root / "depth" / f"{n}.mat")["instance"]
        depth = render(pts, rtilt, k, w, h)
        labels = []
        for line in (root / "label" / f"{n}.txt").read_text().splitlines():
            f = line.split()
            name, x, y, bw, bh = f[0], *map(float, f[1:5])
            centre = np.array(list(map(float, f[5:8])))
            x0, y0 = max(0.0, x), max(0.0, y)
            x1, y1 = min(float(w), x + bw), min(float(h), y + bh)
            if x1 - x0 < 2 or y1 - y0 < 2:
                continue
            labels.append((name, [x0, y0, x1, y1], centre))
        with tempfile.TemporaryDirectory() as t:
            t = pathlib.Path(t)
            depth.astype("<f4").tofile(t / "depth.f32")
            (t / "K.txt").write_text("\n".join(" ".join(str(v) for v in row) for row in k))
            dets = [{"label": "chair", "confidence": 0.9, "box_px": b} for _, b, _ in labels]
            (t / "dets.json").write_text(json.dumps(dets))
            out = subprocess.run(
                [a.mars, "analyze", str(img_path), "--detections", str(t / "dets.json"),
                 "--depth", str(t / "depth.f32"), "--depth-encoding", "f32", "--intrinsics", str(t / "K.txt")],
                capture_output=True, text=True, check=True,
            )
        scene = json.loads(out.stdout)["scene"]
        objs = scene["objects"]
        floor_z = float(np.percentile(pts[:, 2], 1))
        fitted = [n for n in scene["notes"] if "RANSAC" in n]
        print(f"| {n} | (floor) | camera {-floor_z:.2f} m above the point cloud's 1st-percentile height | {fitted[0] if fitted else 'no floor fitted'} | |")
        for (name, _, centre), o in zip(labels, objs):
            truth = float(np.linalg.norm(centre))
            got = o.get("distance_m", {}).get("value_m")
            if got is None:
                print(f"| {n} | {name} | {truth:.2f} | none | |")
                continue
            errors.append(abs(got - truth))
            # Floor distance: labelled centre's horizontal range vs the footprint centre's.
            fp = o.get("footprint", {}).get("centre_m")
            if fp:
                floor_errors.append(abs(np.hypot(*fp) - np.hypot(centre[0], centre[1])))
            print(f"| {n} | {name} | {truth:.2f} | {got:.2f} | {got - truth:+.2f} |")
    if errors:
        print(f"\nmedian |distance error| {np.median(errors):.3f} m over {len(errors)} objects")
    if floor_errors:
        print(f"median |floor range error| {np.median(floor_errors):.3f} m over {len(floor_errors)} objects")


if __name__ == "__main__":
    main()
