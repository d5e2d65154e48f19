"""Overwrite an emission NRRD's data with the dense peer volume of issue 12, made from a density
NRRD of the same size: RGB = 2 x (H, O, S) and A = H + O + S. The emission file's own header is
kept, so nebula reads the result as an emission volume.

    python bench/dense_volume.py DENSITY.nrrd EMISSION.nrrd
"""

import sys

import numpy as np


def split(path):
    data = open(path, "rb").read()
    end = data.index(b"\n\n") + 2
    return data[:end], np.frombuffer(data[end:], dtype="<f4").reshape(-1, 4)


density_path, emission_path = sys.argv[1:3]
_, rho = split(density_path)
header, emission = split(emission_path)
assert rho.shape == emission.shape, "the two volumes differ in size"
dense = np.empty_like(rho)
dense[:, :3] = 2.0 * rho[:, :3]
dense[:, 3] = rho[:, 0] + rho[:, 1] + rho[:, 2]
with open(emission_path, "wb") as f:
    f.write(header)
    f.write(dense.astype("<f4").tobytes())
