"""Render one frame of a run's XDMF sidecar (RUN.xdmf) through VTK's XDMF reader, the reader behind
ParaView's "XDMF Reader", off screen to a PNG: what a ParaView user sees on opening the file, made
without ParaView (no display needed). Needs the `vtk` wheel (pip install vtk); not a dependency of
warpcapsule. The picture in README.md comes from

    warpcapsule run default --set capsule.mesh='"geodesic"' --set capsule.subdivisions=3 \\
        --set membrane.law='"neo-hookean"' --set membrane.G=0.1 --set time.t_end=3 \\
        --set output.interval=0.25 --set output.fields=true -o capsule.h5
    python scripts/xdmf_screenshot.py capsule.xdmf docs/figures/xdmf/capsule_vtk.png --field T_max

It also checks what the reader gives against the run file: the node positions of the frame drawn
and the triangle count.
"""

import argparse
import sys
from pathlib import Path

import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("xdmf")
    ap.add_argument("png")
    ap.add_argument("--field", default="T_max")
    ap.add_argument("--time", type=float, default=None, help="kt of the frame (default: the last)")
    a = ap.parse_args(argv)
    try:
        import vtk
        from vtkmodules.util.numpy_support import vtk_to_numpy
        from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline as S
        from vtkmodules.vtkIOXdmf2 import vtkXdmfReader
    except ImportError:
        sys.exit("xdmf_screenshot needs VTK: pip install vtk")
    import h5py

    r = vtkXdmfReader()
    r.SetFileName(a.xdmf)
    r.UpdateInformation()
    ts = np.array(r.GetOutputInformation(0).Get(S.TIME_STEPS()))
    k = len(ts) - 1 if a.time is None else int(np.argmin(abs(ts - a.time)))
    r.UpdateTimeStep(ts[k])
    g = r.GetOutputDataObject(0)
    h5 = Path(a.xdmf).with_suffix(".h5")
    with h5py.File(h5, "r") as f:
        np.testing.assert_allclose(vtk_to_numpy(g.GetPoints().GetData()), f["frames/x"][k], rtol=0, atol=1e-12)
        assert g.GetNumberOfCells() == f["mesh/cells"].shape[0]
    arr = g.GetPointData().GetArray(a.field)
    if arr is None:
        names = [g.GetPointData().GetArrayName(i) for i in range(g.GetPointData().GetNumberOfArrays())]
        sys.exit(f"--field {a.field!r}: the file has {', '.join(names)}")
    geo = vtk.vtkGeometryFilter()
    geo.SetInputData(g)
    nrm = vtk.vtkPolyDataNormals()
    nrm.SetInputConnection(geo.GetOutputPort())
    nrm.SplittingOff()
    nrm.ConsistencyOn()
    nrm.AutoOrientNormalsOn()
    lut = vtk.vtkLookupTable()
    lut.SetHueRange(0.667, 0.0)
    lut.Build()
    m = vtk.vtkPolyDataMapper()
    m.SetInputConnection(nrm.GetOutputPort())
    m.SetScalarModeToUsePointFieldData()
    m.SelectColorArray(a.field)
    m.SetScalarRange(arr.GetRange())
    m.SetLookupTable(lut)
    actor = vtk.vtkActor()
    actor.SetMapper(m)
    actor.GetProperty().EdgeVisibilityOn()
    actor.GetProperty().SetEdgeColor(0.25, 0.25, 0.25)
    bar = vtk.vtkScalarBarActor()
    bar.SetLookupTable(lut)
    bar.SetTitle(a.field)
    bar.SetNumberOfLabels(4)
    bar.GetTitleTextProperty().SetColor(0, 0, 0)
    bar.GetLabelTextProperty().SetColor(0, 0, 0)
    txt = vtk.vtkTextActor()
    txt.SetInput(f"{Path(a.xdmf).name}, kt = {ts[k]:.2f} (VTK XDMF reader)")
    txt.GetTextProperty().SetColor(0, 0, 0)
    txt.GetTextProperty().SetFontSize(18)
    txt.SetPosition(10, 10)
    ren = vtk.vtkRenderer()
    ren.SetBackground(1, 1, 1)
    for p in (actor, bar, txt):
        ren.AddViewProp(p)
    w = vtk.vtkRenderWindow()
    w.SetOffScreenRendering(1)
    w.AddRenderer(ren)
    w.SetSize(800, 600)
    cam = ren.GetActiveCamera()
    cam.SetPosition(0, 0, 6)
    cam.SetFocalPoint(0, 0, 0)
    cam.SetViewUp(0, 1, 0)
    cam.Elevation(25)
    cam.Azimuth(30)
    ren.ResetCamera()
    w.Render()
    wf = vtk.vtkWindowToImageFilter()
    wf.SetInput(w)
    wf.Update()
    png = vtk.vtkPNGWriter()
    Path(a.png).parent.mkdir(parents=True, exist_ok=True)
    png.SetFileName(a.png)
    png.SetInputConnection(wf.GetOutputPort())
    png.Write()
    print(f"wrote {a.png}: frame {k} of {len(ts)} (kt = {ts[k]:.3g}), {g.GetNumberOfPoints()} nodes, "
          f"{g.GetNumberOfCells()} triangles, {a.field} in [{arr.GetRange()[0]:.4g}, {arr.GetRange()[1]:.4g}]; "
          "positions equal to the run file's")


if __name__ == "__main__":
    main()
