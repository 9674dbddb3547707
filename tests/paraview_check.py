"""Opens a femfree output with VTK's XDMF reader (the reader ParaView uses)
and prints what it found as JSON: the time steps of a time series (the
first step's grid is read), points, cells, arrays and their ranges.
Usage: python paraview_check.py OUTDIR/fields.xdmf"""
import json
import math
import sys

import vtk
from vtk.util.numpy_support import vtk_to_numpy

path = sys.argv[1]
r = vtk.vtkXdmfReader()
r.SetFileName(path)
r.UpdateInformation()
info = r.GetOutputInformation(0)
key = vtk.vtkStreamingDemandDrivenPipeline.TIME_STEPS()
times = [float(t) for t in info.Get(key)] if info.Has(key) else []
r.Update()
out = r.GetOutputDataObject(0)
if out.IsA("vtkMultiBlockDataSet"):
    it = out.NewIterator()
    it.InitTraversal()
    out = it.GetCurrentDataObject()
if out is None or out.GetNumberOfPoints() == 0:
    print(json.dumps({"error": "no grid read"}))
    sys.exit(1)
res = {"times": times, "points": out.GetNumberOfPoints(), "cells": out.GetNumberOfCells(), "cell_type": out.GetCellType(0), "point": {}, "cell": {}}
for kind, data in (("point", out.GetPointData()), ("cell", out.GetCellData())):
    for i in range(data.GetNumberOfArrays()):
        a = data.GetArray(i)
        v = vtk_to_numpy(a)
        res[kind][a.GetName()] = {
            "components": a.GetNumberOfComponents(),
            "tuples": a.GetNumberOfTuples(),
            "finite": bool(all(math.isfinite(float(x)) for x in v.ravel())),
            "max_abs": float(abs(v).max()) if v.size else 0.0,
        }
print(json.dumps(res))
