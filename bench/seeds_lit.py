#!/usr/bin/env python3
"""How many seeds give a lit picture: renders seeds 1..N at 128^3 (256x192, without stars, every
other option at its default) and prints, per seed, the fraction of pixels whose brightest channel
is above 10 % of full scale, then the distribution.

    python3 bench/seeds_lit.py [NEBULA_BINARY] [SEEDS] [extra nebula options...]

Needs numpy and pillow.
"""
import subprocess
import sys
import tempfile

import numpy as np
from PIL import Image

binary = sys.argv[1] if len(sys.argv) > 1 else "target/release/nebula"
count = int(sys.argv[2]) if len(sys.argv) > 2 else 200
extra = sys.argv[3:]
fractions = []
with tempfile.TemporaryDirectory() as tmp:
    for seed in range(1, count + 1):
        out = f"{tmp}/s.png"
        subprocess.run([binary, "render", "-q", "--size", "128", "--width", "256", "--height", "192",
                        "--seed", str(seed), "--no-stars", *extra, "-o", out], check=True)
        rgb = np.asarray(Image.open(out).convert("RGB"))
        lit = float((rgb.max(axis=2) > 25.5).mean())
        fractions.append(lit)
        print(f"seed {seed:4d}: {100 * lit:5.1f} % lit", flush=True)
f = np.array(fractions)
print(f"seeds: {len(f)}; lighting >= 10 %: {100 * (f >= 0.10).mean():.1f} %; under 3 %: {(f < 0.03).sum()}")
print("percentiles of the lit fraction (%): min {:.1f}, 5th {:.1f}, 25th {:.1f}, median {:.1f}, 75th {:.1f}, max {:.1f}"
      .format(*(100 * np.percentile(f, [0, 5, 25, 50, 75, 100]))))
