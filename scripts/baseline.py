#!/usr/bin/env python3
"""Runs `mars analyze` on every photo of a folder and prints what the
built-in path found: detections (label and confidence) and ranked risks.

Usage: scripts/baseline.py DIR [--mars target/release/mars] [--profile NAME]
"""

import argparse
import json
import pathlib
import subprocess
import sys


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--mars", default="target/release/mars")
    ap.add_argument("--profile", default="default")
    a = ap.parse_args()
    photos = sorted(
        (p for p in pathlib.Path(a.dir).iterdir() if p.suffix.lower() in {".jpg", ".jpeg", ".png", ".webp"}),
        key=lambda p: (len(p.stem), p.stem),
    )
    if not photos:
        sys.exit(f"no photos in {a.dir}")
    print("| photo | detected (confidence) | risks (level) |")
    print("|---|---|---|")
    for p in photos:
        out = subprocess.run([a.mars, "analyze", str(p), "--profile", a.profile], capture_output=True, text=True)
        if out.returncode != 0:
            print(f"| {p.name} | error: {out.stderr.strip()} | |")
            continue
        r = json.loads(out.stdout)
        objs = r["scene"]["objects"]
        dets = ", ".join(f"{o['label']} {o['confidence']:.2f}" for o in objs) or "nothing"
        risks = ", ".join(f"{k['id']} ({k['level']})" for k in (r["risks"] or {}).get("risks", [])) or "none"
        print(f"| {p.name} | {dets} | {risks} |")


if __name__ == "__main__":
    main()
