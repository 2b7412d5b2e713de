"""Small geometric tools the builder needs: ray casting, sphere fitting, areas and normals."""

from __future__ import annotations

import numpy as np

from afm.raycast import ray_triangle

# Rays tested against every triangle at once: bounds the memory of the (rays, triangles)
# temporaries, whatever the number of rays.
RAY_CHUNK = 512


def vertex_areas(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(V,) area each vertex stands for: a third of the area of every triangle around it."""
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    out = np.zeros(len(vertices))
    for k in range(3):
        np.add.at(out, triangles[:, k], area / 3.0)
    return out


def surface_centroid(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Area-weighted centre of gravity of a surface."""
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    return ((a + b + c) / 3.0 * area[:, None]).sum(axis=0) / area.sum()


def ray_triangle_distances(
    origins: np.ndarray, directions: np.ndarray, vertices: np.ndarray, triangles: np.ndarray
) -> np.ndarray:
    """(R,) distance along each unit ray to the nearest triangle hit (inf for a miss).

    Moller-Trumbore over every (ray, triangle) pair: meant for small meshes such as the jaw.
    """
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    out = np.full(len(origins), np.inf)
    for start in range(0, len(origins), RAY_CHUNK):
        o = origins[start : start + RAY_CHUNK, None, :]
        d = directions[start : start + RAY_CHUNK, None, :]
        ok, u, v, t = ray_triangle(o, d, a[None], b[None], c[None])
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
        out[start : start + RAY_CHUNK] = np.where(hit, t, np.inf).min(axis=1)
    return out


def first_hits(
    origins: np.ndarray,
    directions: np.ndarray,
    vertices: np.ndarray,
    triangles: np.ndarray,
    skip: float,
) -> np.ndarray:
    """(R,) distance to the first surface hit farther than ``skip`` along each ray (inf if none).

    Uses VTK's OBB tree, so that it scales to whole heads.
    """
    from vtkmodules.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray
    from vtkmodules.vtkCommonCore import vtkPoints
    from vtkmodules.vtkCommonDataModel import vtkCellArray, vtkPolyData
    from vtkmodules.vtkFiltersGeneral import vtkOBBTree

    points = vtkPoints()
    points.SetData(numpy_to_vtk(np.ascontiguousarray(vertices, dtype=np.float64), deep=True))
    cells = vtkCellArray()
    connectivity = np.ascontiguousarray(triangles, dtype=np.int64).reshape(-1)
    offsets = np.arange(0, len(connectivity) + 1, 3, dtype=np.int64)
    cells.SetData(
        numpy_to_vtkIdTypeArray(offsets, deep=True),
        numpy_to_vtkIdTypeArray(connectivity, deep=True),
    )
    mesh = vtkPolyData()
    mesh.SetPoints(points)
    mesh.SetPolys(cells)
    tree = vtkOBBTree()
    tree.SetDataSet(mesh)
    tree.BuildLocator()
    reach = float(np.linalg.norm(np.ptp(vertices, axis=0))) * 2.0
    hits = vtkPoints()
    out = np.full(len(origins), np.inf)
    for i, (o, d) in enumerate(zip(origins, directions, strict=True)):
        start = o + d * skip
        if tree.IntersectWithLine(start.tolist(), (start + d * reach).tolist(), hits, None):
            found = np.array([hits.GetPoint(k) for k in range(hits.GetNumberOfPoints())])
            out[i] = skip + float(np.linalg.norm(found - start, axis=1).min())
    return out


def fit_sphere(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares sphere through points: (centre, radius)."""
    points = np.asarray(points, dtype=np.float64)
    a = np.column_stack([2 * points, np.ones(len(points))])
    b = (points**2).sum(axis=1)
    solution, *_ = np.linalg.lstsq(a, b, rcond=None)
    centre = solution[:3]
    radius = float(np.sqrt(solution[3] + centre @ centre))
    return centre, radius
