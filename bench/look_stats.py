#!/usr/bin/env python3
"""The look against photographs: renders seeds with every default (1024x768, 256^3 unless told) and
runs ../shared/tools/photo_stats.py over them, which prints the ten statistics, their medians and
whether each lies in the range of 17 real H II region images.

    python3 bench/look_stats.py [NEBULA_BINARY] [SEEDS] [OUT_DIR] [extra nebula options...]

SEEDS is a range like 1-8 (the default) or a list like 1,5,9. The renders are kept in OUT_DIR
(default a temporary folder). Exit status: photo_stats.py's (0 when every median is in range).
"""
import os
import subprocess
import sys
import tempfile

here = os.path.dirname(os.path.abspath(__file__))
binary = sys.argv[1] if len(sys.argv) > 1 else "target/release/nebula"
spec = sys.argv[2] if len(sys.argv) > 2 else "1-8"
out = sys.argv[3] if len(sys.argv) > 3 else None
extra = sys.argv[4:]
if "-" in spec:
    lo, hi = spec.split("-")
    seeds = list(range(int(lo), int(hi) + 1))
else:
    seeds = [int(s) for s in spec.split(",")]
stats = os.path.join(here, "..", "..", "shared", "tools", "photo_stats.py")
with tempfile.TemporaryDirectory() as tmp:
    folder = out or tmp
    os.makedirs(folder, exist_ok=True)
    paths = []
    for seed in seeds:
        path = os.path.join(folder, f"seed-{seed}.png")
        subprocess.run([binary, "render", "-q", "--seed", str(seed), *extra, "-o", path], check=True)
        paths.append(path)
    sys.exit(subprocess.run([sys.executable, stats, *paths]).returncode)
