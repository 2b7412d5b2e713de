"""Every VTK and pyvista name the player uses, imported in one place (as pyvista's own _vtk.py):
the renderer and the pictures of `afm anatomy`, `afm points` and `afm snapshot` take them from here.

Importing this module loads VTK and pyvista (about a second, mostly pyvista.plotting, which
loads matplotlib) but makes no window. VTK reads ``VTK_DEFAULT_OPENGL_WINDOW`` when it makes
one, so `player.backend.use_backend` must run before the first `Plotter`, not before this import.
"""

# ruff: noqa: F401

import vtkmodules.vtkRenderingOpenGL2  # registers the OpenGL implementations of the classes below
from pyvista import Light, Plotter, PolyData, Sphere, Spline, Texture, Tube
from vtkmodules.util.numpy_support import numpy_to_vtk, vtk_to_numpy
from vtkmodules.vtkCommonCore import vtkUnsignedCharArray
from vtkmodules.vtkRenderingCore import vtkActor, vtkPolyDataMapper
