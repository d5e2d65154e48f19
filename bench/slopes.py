#!/usr/bin/env python3
"""The power-spectrum slope of the default picture, seed by seed: renders seeds 1..N at 1024x768
without stars (every other option at its default, or as given) and prints the slope over
k = 8..96 of each, as ../shared/tools/spectrum.py measures it (real H II regions: -2.2 to -2.9).

    python3 bench/slopes.py [NEBULA_BINARY] [SEEDS] [extra nebula options...]

Needs numpy and pillow, and the spectrum tool beside the repository (../shared/tools) or at
$SPECTRUM_TOOL.
"""
import os
import subprocess
import sys
import tempfile

binary = sys.argv[1] if len(sys.argv) > 1 else "target/release/nebula"
count = int(sys.argv[2]) if len(sys.argv) > 2 else 8
extra = sys.argv[3:]
tool = os.environ.get("SPECTRUM_TOOL", os.path.join(os.path.dirname(__file__), "../../shared/tools/spectrum.py"))
sys.path.insert(0, os.path.dirname(os.path.abspath(tool)))
import spectrum  # noqa: E402

slopes = []
with tempfile.TemporaryDirectory() as tmp:
    for seed in range(1, count + 1):
        out = f"{tmp}/{seed}.png"
        subprocess.run([binary, "render", "-q", "--seed", str(seed), "--no-stars", *extra, "-o", out], check=True)
        profile, n = spectrum.ring_profile(out)
        slope = spectrum.fit(profile, 8, 96)
        slopes.append(slope)
        print(f"seed {seed}: slope {slope:.2f}", flush=True)
inside = sum(-2.9 <= s <= -2.2 for s in slopes)
print(f"{inside} of {len(slopes)} seeds within [-2.9, -2.2]; mean {sum(slopes) / len(slopes):.2f}, "
      f"range [{min(slopes):.2f}, {max(slopes):.2f}]")
