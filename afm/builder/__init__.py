"""afm.builder: the physically based face model of the paper (Fratarcangeli's, section 3; see
docs/builder.md), and the morph targets it makes.

`build_anatomy` turns a skin mesh and its feature points into an `Anatomy` (multi-layer skin,
25 muscles placed from the feature points, skull and movable jaw, eyeballs); `Anatomy.solve`
finds the skin's equilibrium for a muscle and jaw configuration. Only the commands that build or
picture a model import this package (`afm build`, `afm build-batch`, `afm anatomy`, `afm points`),
and the benchmarks and tests; playing (`afmplay`, `afm snapshot`, `check`, `export`) never does.
"""

from afm.builder.anatomy import Anatomy, MissingFeaturePoints, build_anatomy
from afm.builder.muscles import MUSCLE_NAMES
from afm.builder.params import BuilderParams, JawParams, LayerParams, MuscleParams, SolverParams
from afm.builder.skull import JawPose

__all__ = [
    "MUSCLE_NAMES",
    "Anatomy",
    "BuilderParams",
    "JawParams",
    "JawPose",
    "LayerParams",
    "MissingFeaturePoints",
    "MuscleParams",
    "SolverParams",
    "build_anatomy",
]
