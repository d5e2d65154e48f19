"""Render a nebula emission NRRD with VTK's CPU ray caster and report the time per frame.

vtkFixedPointVolumeRayCastMapper on the same volume, camera, image size and sample distance as
`nebula render --preset thesis`: four dependent components (r, g, b drive the colour directly,
alpha goes through a linear opacity ramp), no shading, no automatic sample-distance changes.
Prints one line: `vtk <seconds per frame> <frames>`.
"""

import sys
import time

import numpy as np
import vtk
from vtk.util import numpy_support


def read_nrrd(path):
    with open(path, "rb") as f:
        header = {}
        assert f.readline().startswith(b"NRRD"), "not a NRRD file"
        while True:
            line = f.readline().decode().rstrip("\n")
            if not line:
                break
            if line.startswith("#") or ":=" in line:
                continue
            key, value = line.split(": ", 1)
            header[key] = value
        sizes = [int(s) for s in header["sizes"].split()]
        assert header["type"] == "float" and header["encoding"] == "raw" and header["endian"] == "little"
        data = np.fromfile(f, dtype="<f4", count=int(np.prod(sizes)))
    return data.reshape(sizes[3], sizes[2], sizes[1], sizes[0]), sizes[1]


def main():
    path, width, height, frames = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
    eye = [float(v) for v in sys.argv[5].split(",")]
    fov = float(sys.argv[6])
    data, n = read_nrrd(path)

    image = vtk.vtkImageData()
    image.SetDimensions(n, n, n)
    image.SetSpacing(2.0 / n, 2.0 / n, 2.0 / n)
    image.SetOrigin(-1.0 + 1.0 / n, -1.0 + 1.0 / n, -1.0 + 1.0 / n)
    # Unsigned char per channel, as VTK's fixed-point mapper prefers for dependent RGBA.
    scaled = np.clip(data / max(float(data.max()), 1e-12), 0.0, 1.0)
    rgba = (scaled * 255.0 + 0.5).astype(np.uint8).reshape(-1, 4)
    array = numpy_support.numpy_to_vtk(rgba, deep=True, array_type=vtk.VTK_UNSIGNED_CHAR)
    array.SetNumberOfComponents(4)
    image.GetPointData().SetScalars(array)

    mapper = vtk.vtkFixedPointVolumeRayCastMapper()
    mapper.SetInputData(image)
    mapper.SetAutoAdjustSampleDistances(0)
    mapper.SetSampleDistance(2.0 / 200.0)
    mapper.SetImageSampleDistance(1.0)

    prop = vtk.vtkVolumeProperty()
    prop.IndependentComponentsOff()
    prop.ShadeOff()
    prop.SetInterpolationTypeToLinear()
    opacity = vtk.vtkPiecewiseFunction()
    opacity.AddPoint(0.0, 0.0)
    opacity.AddPoint(255.0, 0.02)
    prop.SetScalarOpacity(opacity)

    volume = vtk.vtkVolume()
    volume.SetMapper(mapper)
    volume.SetProperty(prop)

    renderer = vtk.vtkRenderer()
    renderer.SetBackground(0.0, 0.0, 0.0)
    renderer.AddVolume(volume)
    camera = renderer.GetActiveCamera()
    camera.SetPosition(*eye)
    camera.SetFocalPoint(0.0, 0.0, 0.0)
    camera.SetViewUp(0.0, 1.0, 0.0)
    camera.SetViewAngle(fov)
    renderer.ResetCameraClippingRange()

    window = vtk.vtkRenderWindow()
    window.SetOffScreenRendering(1)
    window.SetSize(width, height)
    window.AddRenderer(renderer)
    window.Render()  # warm-up: builds the mapper's internal tables

    times = []
    for _ in range(frames):
        volume.Modified()
        start = time.perf_counter()
        window.Render()
        times.append(time.perf_counter() - start)
    times.sort()
    print(f"vtk {times[len(times) // 2]:.4f} {frames} threads={mapper.GetNumberOfThreads()}")


if __name__ == "__main__":
    main()
