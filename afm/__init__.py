"""afm: the Animatable Face Model, its .afm file, and mesh and feature-point import.

Imports are light: numpy and fapstream only (scipy, meshio and VTK load where they are used).
"""

from afm.errors import AFMError, AFMFormatError, FapuError, FDPError, MeshError
from afm.fapu import Fapu, measure_fapu
from afm.fdp import FdpEntry, FdpFile, read_fdp, resolve_fdps, write_fdp
from afm.mesh import ImportedMesh, read_mesh, write_mesh
from afm.model import (
    ROLES,
    AnimatableFaceModel,
    Displacement,
    JawJoint,
    Material,
    MorphKey,
    MorphTarget,
    Part,
    RigidChannel,
)
from afm.storage import load, save

__version__ = "0.1.0"

__all__ = [
    "AFMError",
    "AFMFormatError",
    "AnimatableFaceModel",
    "Displacement",
    "FDPError",
    "Fapu",
    "FapuError",
    "FdpEntry",
    "FdpFile",
    "ImportedMesh",
    "JawJoint",
    "Material",
    "MeshError",
    "MorphKey",
    "MorphTarget",
    "Part",
    "ROLES",
    "RigidChannel",
    "load",
    "measure_fapu",
    "read_fdp",
    "read_mesh",
    "resolve_fdps",
    "save",
    "write_fdp",
    "write_mesh",
]
