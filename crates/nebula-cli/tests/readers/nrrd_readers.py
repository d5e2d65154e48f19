"""Reads a NRRD file with three readers that are not ours and prints what each one found.

    python nrrd_readers.py FILE X,Y,Z [X,Y,Z ...]

For pynrrd, SimpleITK and VTK's vtkNrrdReader (ParaView's), one line each:
`READER dimensions=a,b,c spacing=x,y,z origin=x,y,z components=k values=v,..;v,..` with the
components of each given voxel, voxels separated by semicolons.
"""
import sys


def line(name, found):
    joined = lambda values: ",".join(repr(float(v)) for v in values)
    fields = [
        "dimensions=" + ",".join(str(int(v)) for v in found["dimensions"]),
        "spacing=" + joined(found["spacing"]),
        "origin=" + joined(found["origin"]),
        "components=%d" % found["components"],
        "values=" + ";".join(joined(v) for v in found["values"]),
    ]
    return name + " " + " ".join(fields)


def main():
    path = sys.argv[1]
    voxels = [tuple(int(v) for v in arg.split(",")) for arg in sys.argv[2:]]
    found = {}

    import nrrd
    data, header = nrrd.read(path)
    spatial = [d for d in header["space directions"] if d is not None and all(v == v for v in d)]
    scalar = data.ndim == 3
    found["pynrrd"] = {
        "dimensions": list(data.shape[-3:]),
        "spacing": [float(d[i]) for i, d in enumerate(spatial)],
        "origin": [float(v) for v in header["space origin"]],
        "components": 1 if scalar else int(data.shape[0]),
        "values": [
            [float(data[x, y, z])] if scalar else [float(v) for v in data[:, x, y, z]] for x, y, z in voxels
        ],
    }

    import SimpleITK as sitk
    image = sitk.ReadImage(path)
    found["simpleitk"] = {
        "dimensions": list(image.GetSize()),
        "spacing": list(image.GetSpacing()),
        "origin": list(image.GetOrigin()),
        "components": image.GetNumberOfComponentsPerPixel(),
        "values": [
            [float(v) for v in (image.GetPixel(v) if image.GetNumberOfComponentsPerPixel() > 1 else [image.GetPixel(v)])]
            for v in voxels
        ],
    }

    # Only the IO module: the whole of `vtk` would load its rendering libraries too.
    from vtkmodules.vtkIOImage import vtkNrrdReader
    reader = vtkNrrdReader()
    reader.SetFileName(path)
    reader.Update()
    grid = reader.GetOutput()
    scalars = grid.GetPointData().GetScalars()
    nx, ny, _ = grid.GetDimensions()
    found["vtk"] = {
        "dimensions": list(grid.GetDimensions()),
        "spacing": list(grid.GetSpacing()),
        "origin": list(grid.GetOrigin()),
        "components": scalars.GetNumberOfComponents(),
        "values": [list(scalars.GetTuple(x + nx * (y + ny * z))) for x, y, z in voxels],
    }
    for name, what in found.items():
        print(line(name, what))


if __name__ == "__main__":
    main()
