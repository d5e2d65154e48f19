#!/usr/bin/env python3
"""A contact sheet of seeds: renders seeds 1..N with every default (256x192 each, 128^3) and lays
them out in rows of six, each labelled by its seed, for docs/.

    python3 bench/contact_sheet.py [NEBULA_BINARY] [OUT.png] [SEEDS] [extra nebula options...]

Needs pillow.
"""
import subprocess
import sys
import tempfile

from PIL import Image, ImageDraw

binary = sys.argv[1] if len(sys.argv) > 1 else "target/release/nebula"
out = sys.argv[2] if len(sys.argv) > 2 else "docs/seeds.png"
count = int(sys.argv[3]) if len(sys.argv) > 3 else 24
extra = sys.argv[4:]
w, h, columns = 256, 192, 6
rows = (count + columns - 1) // columns
sheet = Image.new("RGB", (columns * w, rows * h))
draw = ImageDraw.Draw(sheet)
with tempfile.TemporaryDirectory() as tmp:
    for k in range(count):
        seed = k + 1
        path = f"{tmp}/{seed}.png"
        subprocess.run([binary, "render", "-q", "--size", "128", "--width", str(w), "--height", str(h),
                        "--seed", str(seed), *extra, "-o", path], check=True)
        x, y = (k % columns) * w, (k // columns) * h
        sheet.paste(Image.open(path).convert("RGB"), (x, y))
        draw.text((x + 6, y + 4), f"seed {seed}", fill=(200, 200, 200))
sheet.save(out)
print(f"wrote {out}")
