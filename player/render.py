"""Offscreen rendering of a face model: one window, one actor per part, a frame per pose.

>>> with Renderer(afm.load("face.afm"), size=(640, 480), camera="three_quarter_left") as r:
...     image = r.render(pose)          # (480, 640, 3) uint8              # doctest: +SKIP

The window is made once and reused: a frame writes the pose's positions into each part's points,
recomputes the vertex normals (so shading follows the deformation), renders and reads the pixels
back. VTK is imported only when a `Renderer` is made, after `player.backend` has chosen an
OpenGL that works, so importing this module is cheap.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from afm.model import AnimatableFaceModel, Part
from player import backend as _backend
from player.animator import Pose
from player.blend import Rig
from player.cameras import Camera, clipping_range, frame_camera

Color = tuple[float, float, float]

#: Colour names that `parse_color` knows (RGB 0..1); hex and "R,G,B" cover the rest.
COLOR_NAMES: dict[str, Color] = {
    "black": (0.0, 0.0, 0.0),
    "white": (1.0, 1.0, 1.0),
    "gray": (0.5, 0.5, 0.5),
    "grey": (0.5, 0.5, 0.5),
    "darkgray": (0.16, 0.16, 0.17),
    "darkgrey": (0.16, 0.16, 0.17),
    "lightgray": (0.83, 0.83, 0.83),
    "lightgrey": (0.83, 0.83, 0.83),
    "slate": (0.18, 0.2, 0.24),
    "navy": (0.0, 0.0, 0.5),
    "blue": (0.0, 0.0, 1.0),
    "green": (0.0, 0.5, 0.0),
    "red": (1.0, 0.0, 0.0),
    "beige": (0.96, 0.96, 0.86),
}

ANTI_ALIASING = ("none", "fxaa", "msaa")


def parse_color(value: str | tuple[float, float, float]) -> Color:
    """RGB 0..1 from a name (`COLOR_NAMES`), ``#rrggbb``/``#rgb``, ``R,G,B`` (0..255 or 0..1)."""
    if not isinstance(value, str):
        rgb = tuple(float(x) for x in value)
        if len(rgb) != 3 or not all(0.0 <= x <= 1.0 for x in rgb):
            raise ValueError(f"a colour is 3 numbers from 0 to 1, got {value!r}")
        return rgb  # type: ignore[return-value]
    text = value.strip().lower()
    if text in COLOR_NAMES:
        return COLOR_NAMES[text]
    try:
        if text.startswith("#") and len(text) in (4, 7):
            digits = text[1:] if len(text) == 7 else "".join(c * 2 for c in text[1:])
            return tuple(int(digits[i : i + 2], 16) / 255 for i in (0, 2, 4))  # type: ignore[return-value]
        numbers = [float(x) for x in text.split(",")]
        if len(numbers) == 3 and all(0 <= x <= 255 for x in numbers):
            scale = 255.0 if any(x > 1 for x in numbers) else 1.0
            return tuple(x / scale for x in numbers)  # type: ignore[return-value]
    except ValueError:
        pass
    raise ValueError(
        f"cannot read colour {value!r}: give a name ({', '.join(sorted(COLOR_NAMES))}), "
        "#rrggbb, or R,G,B"
    )


#: The background of afmplay's videos (a dark grey that keeps the face's edge visible).
VIDEO_BACKGROUND = "#292a2d"
MAX_SIDE = 8192  # beyond what most OpenGL drivers give an offscreen framebuffer
MIN_SIDE = 16


def parse_size(value: str | tuple[int, int]) -> tuple[int, int]:
    """``WIDTHxHEIGHT`` in pixels (e.g. ``640x480``), each side `MIN_SIDE`..`MAX_SIDE`;
    raises ValueError saying what is wrong."""
    if isinstance(value, str):
        parts = value.strip().lower().split("x")
        if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
            raise ValueError(f"{value!r} is not WIDTHxHEIGHT in pixels (e.g. 640x480)")
        width, height = (int(p) for p in parts)
    else:
        try:
            width, height = (int(x) for x in value)
        except (TypeError, ValueError):
            raise ValueError(f"{value!r} is not (width, height) in pixels") from None
    if not (MIN_SIDE <= width <= MAX_SIDE and MIN_SIDE <= height <= MAX_SIDE):
        raise ValueError(f"{width}x{height}: each side must be {MIN_SIDE}..{MAX_SIDE} pixels")
    return width, height


@dataclass(frozen=True)
class RenderOptions:
    """How frames look.

    ``size`` is (width, height) in pixels; ``camera`` a name from `player.cameras.CAMERA_NAMES`
    or a `Camera`; ``background`` anything `parse_color` reads; ``anti_aliasing`` "none", "fxaa"
    (a post-pass: 2-3 times a plain frame's time under a software OpenGL) or "msaa"
    (multisampling: 3-4 times); off by default, see docs/player.md.
    """

    size: tuple[int, int] = (640, 480)
    camera: str | Camera = "front"
    background: str | Color = (0.16, 0.16, 0.17)
    anti_aliasing: str = "none"

    def __post_init__(self) -> None:
        width, height = (int(x) for x in self.size)
        if width < 1 or height < 1:
            raise ValueError(f"size must be positive, got {width}x{height}")
        object.__setattr__(self, "size", (width, height))
        object.__setattr__(self, "background", parse_color(self.background))
        if self.anti_aliasing not in ANTI_ALIASING:
            raise ValueError(f"anti_aliasing must be one of {', '.join(ANTI_ALIASING)}")


# -- looks ---------------------------------------------------------------------------------------

# (ambient, diffuse) per role; colour, specular and its power come from the part's material.
_SHADING = {
    "skin": (0.10, 0.90),
    "eye_l": (0.15, 0.85),
    "eye_r": (0.15, 0.85),
    "teeth_upper": (0.20, 0.80),
    "teeth_lower": (0.20, 0.80),
    "tongue": (0.10, 0.90),
    "other": (0.10, 0.90),
}

# Key, fill and rim, as camera lights (camera at +z looking at the origin, +y up in its frame):
# a warm key above and to the left, a dim cool fill from the right, a rim from behind and above
# that outlines the head against the background.
_LIGHTS = (
    ((-0.6, 0.7, 1.0), (1.0, 0.96, 0.9), 0.85),
    ((0.9, 0.0, 0.6), (0.85, 0.9, 1.0), 0.35),
    ((0.3, 0.9, -1.0), (1.0, 1.0, 1.0), 0.55),
)

_IRIS = np.array([72, 98, 128], np.float64)
_PUPIL = np.array([12, 10, 10], np.float64)
_IRIS_HALF_ANGLE = math.radians(28.0)  # an iris 11-12 mm across on a 24 mm eyeball
_PUPIL_HALF_ANGLE = math.radians(11.0)


def eye_colors(part: Part) -> np.ndarray:
    """(V, 3) uint8 vertex colours for an eyeball: its own, or sclera, iris and pupil about +z.

    MPEG-4's neutral eyes look along +z, so the iris is the cap of vertices whose direction from
    the eyeball's centre is near +z; the colours move with the vertices when the eye turns.
    """
    if part.colors is not None:
        return part.colors
    sclera = np.clip(np.array(part.material.color) * 255, 0, 255)
    direction = part.vertices - part.vertices.mean(axis=0)
    length = np.linalg.norm(direction, axis=1)
    angle = np.arccos(np.clip(direction[:, 2] / np.where(length > 0, length, 1), -1, 1))
    colors = np.where(
        (angle < _PUPIL_HALF_ANGLE)[:, None],
        _PUPIL,
        np.where((angle < _IRIS_HALF_ANGLE)[:, None], _IRIS, sclera),
    )
    return colors.astype(np.uint8)


# -- normals -------------------------------------------------------------------------------------


def weld_exact(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Merge vertices at exactly the same position: ((V,) welded index of each, (W, 3) positions).

    UV seams split a vertex into exact copies (afm's importers copy them), so this finds them
    without `Part.welded`'s tolerance search, and without importing scipy (a third of a second).
    """
    unique, representative = np.unique(vertices, axis=0, return_inverse=True)
    return representative.ravel().astype(np.intp), unique


class SmoothNormals:
    """Area-weighted vertex normals of a fixed triangulation, recomputed fast for new positions.

    Seam duplicates (vertices split for UVs) get the normals of the welded surface, so seams do
    not show. Per frame: each triangle's cross product (its length is twice the area, hence the
    area weights), summed around each welded vertex with `np.bincount`. Coordinates are handled
    as three separate arrays: gathering 1-D arrays is several times faster than (T, 3) rows.
    """

    def __init__(self, part: Part) -> None:
        triangles = part.triangles.astype(np.intp)
        self.corners = np.ascontiguousarray(triangles.T)  # (3, T)
        self.representative, welded = weld_exact(part.vertices)
        self.n_welded = len(welded)
        self.welded_corners = self.representative[self.corners]  # (3, T) welded vertex ids

    def __call__(self, points: np.ndarray, out: np.ndarray) -> None:
        """Write unit normals of ``points`` (V, 3) float32 into ``out`` (V, 3) float32."""
        if self.corners.shape[1] == 0:
            out[:] = (0.0, 0.0, 1.0)
            return
        x, y, z = np.ascontiguousarray(points.T, dtype=np.float32)
        i0, i1, i2 = self.corners
        x0, y0, z0 = x[i0], y[i0], z[i0]
        ux, uy, uz = x[i1] - x0, y[i1] - y0, z[i1] - z0
        wx, wy, wz = x[i2] - x0, y[i2] - y0, z[i2] - z0
        summed = np.zeros((3, self.n_welded))
        for k, face in enumerate((uy * wz - uz * wy, uz * wx - ux * wz, ux * wy - uy * wx)):
            for corner in self.welded_corners:
                summed[k] += np.bincount(corner, face, minlength=self.n_welded)
        length = np.sqrt(np.einsum("ij,ij->j", summed, summed))
        summed /= np.maximum(length, 1e-30)
        out[:] = summed.T[self.representative]


def hidden_side(part: Part) -> str | None:
    """The side of the part's triangles that can never be seen: "back", "front" or None.

    A closed, consistently wound surface (each edge used once in each direction) only ever shows
    its outside: "back" if its triangles wind outwards (positive volume), "front" if the mesh is
    inside out. Anything open or inconsistently wound (a face mask, a mouth hole) shows both.
    """
    representative, welded = weld_exact(part.vertices)
    triangles = representative[part.triangles].astype(np.int64)
    if len(triangles) == 0:
        return None
    n = int(triangles.max()) + 1
    heads, tails = triangles.ravel(), np.roll(triangles, -1, axis=1).ravel()
    edges = heads * n + tails
    unique = np.unique(edges)
    if len(unique) != len(edges) or not np.isin(tails * n + heads, unique).all():
        return None
    v = welded.astype(np.float64)
    a, b, c = (v[triangles[:, k]] for k in range(3))
    volume = float(np.einsum("ij,ij->", a, np.cross(b, c))) / 6.0
    if volume == 0:
        return None
    return "back" if volume > 0 else "front"


def preload() -> None:
    """Import VTK and pyvista now (no window is made), e.g. while the backend is probed."""
    from player import _vtk  # noqa: F401


# -- the renderer --------------------------------------------------------------------------------


class _PartActor:
    """One part on screen: its VTK mesh, the numpy views that a frame writes into, its actor."""

    def __init__(self, part: Part, vtk) -> None:
        self.normals = SmoothNormals(part)
        self.mesh = vtk.PolyData.from_regular_faces(part.vertices.copy(), part.triangles)
        self._points_array = self.mesh.GetPoints().GetData()
        self.points = vtk.vtk_to_numpy(self._points_array)
        normals = np.zeros((len(part), 3), np.float32)
        self._normals_array = vtk.numpy_to_vtk(normals, deep=True)
        self._normals_array.SetName("Normals")
        self.mesh.GetPointData().SetNormals(self._normals_array)
        self.normal_values = vtk.vtk_to_numpy(self._normals_array)
        self.normals(self.points, self.normal_values)

        mapper = vtk.vtkPolyDataMapper()
        mapper.SetInputData(self.mesh)
        mapper.ScalarVisibilityOff()
        self.actor = vtk.vtkActor()
        self.actor.SetMapper(mapper)
        prop = self.actor.GetProperty()
        material = part.material
        ambient, diffuse = _SHADING.get(part.role, _SHADING["other"])
        prop.SetColor(*material.color)
        prop.SetAmbient(ambient)
        prop.SetDiffuse(diffuse)
        prop.SetSpecular(material.specular)
        prop.SetSpecularPower(material.specular_power)
        prop.SetInterpolationToPhong()
        # Skipping the faces that can never be seen saves about a third of a frame under a
        # software OpenGL; open surfaces (a face mask, an open mouth) keep both sides.
        hidden = hidden_side(part)
        prop.SetBackfaceCulling(hidden == "back")
        prop.SetFrontfaceCulling(hidden == "front")

        if part.uvs is not None and material.texture is not None:
            self.mesh.active_texture_coordinates = part.uvs
            texture = vtk.Texture(np.ascontiguousarray(material.texture))
            texture.SetInterpolate(True)
            self.actor.SetTexture(texture)
            prop.SetColor(1.0, 1.0, 1.0)  # the texture's own colours, only shaded
        elif part.role in ("eye_l", "eye_r") or part.colors is not None:
            colors = eye_colors(part) if part.role.startswith("eye") else part.colors
            self.mesh.point_data["RGB"] = colors
            self.mesh.point_data.active_scalars_name = "RGB"
            mapper.SetColorModeToDirectScalars()
            mapper.SetScalarModeToUsePointData()
            mapper.ScalarVisibilityOn()

    def update(self, positions: np.ndarray) -> None:
        self.points[:] = positions
        self.normals(self.points, self.normal_values)
        # VTK re-uploads the arrays that say they changed (the mesh's time follows theirs).
        self._points_array.Modified()
        self._normals_array.Modified()


class Renderer:
    """Renders poses of ``model`` offscreen into (H, W, 3) uint8 images.

    Parameters
    ----------
    model : AnimatableFaceModel or Rig
    options : RenderOptions, optional
    **changes
        Fields of `RenderOptions` to change (``size=(320, 240)``, ``camera="profile_left"``...).

    Raises `player.backend.BackendError` when no offscreen OpenGL works. Close it (or use it as a
    context manager) to free the window.
    """

    def __init__(
        self,
        model: AnimatableFaceModel | Rig,
        options: RenderOptions | None = None,
        **changes,
    ) -> None:
        self._plotter = None
        self.model = model.model if isinstance(model, Rig) else model
        self.options = dataclasses.replace(options or RenderOptions(), **changes)
        self.backend = _backend.use_backend()
        from player import _vtk

        width, height = self.options.size
        plotter = _vtk.Plotter(off_screen=True, window_size=[width, height], lighting="none")
        self._plotter = plotter
        plotter.set_background(self.options.background)
        plotter.disable_anti_aliasing()
        if self.options.anti_aliasing == "msaa":
            plotter.enable_anti_aliasing("msaa")
        elif self.options.anti_aliasing == "fxaa":
            # VTK's own FXAA: pyvista swaps in SSAA (much slower) under EGL and OSMesa.
            plotter.renderer.SetUseFXAA(True)
        self._parts = {name: _PartActor(part, _vtk) for name, part in self.model.parts.items()}
        for part in self._parts.values():
            plotter.renderer.AddActor(part.actor)
        for position, color, intensity in _LIGHTS:
            plotter.add_light(
                _vtk.Light(
                    position=position,
                    focal_point=(0, 0, 0),
                    color=color,
                    intensity=intensity,
                    light_type="camera light",
                )
            )
        self._window = plotter.ren_win
        self._pixels = _vtk.vtkUnsignedCharArray()
        self._to_numpy = _vtk.vtk_to_numpy
        self.set_camera(self.options.camera)

    @property
    def size(self) -> tuple[int, int]:
        return self.options.size

    def neutral_points(self) -> np.ndarray:
        return np.concatenate([p.vertices for p in self.model.parts.values()])

    def feature_points(self) -> np.ndarray:
        return np.array([self.model.fdp_position(name) for name in self.model.fdps]).reshape(-1, 3)

    def set_camera(self, camera: str | Camera) -> Camera:
        """Aim the camera: a name (framed from the feature points and bounds) or a `Camera`."""
        points = self.neutral_points()
        if isinstance(camera, str):
            width, height = self.options.size
            camera = frame_camera(camera, points, self.feature_points(), aspect=width / height)
        vtk_camera = self._plotter.renderer.GetActiveCamera()
        vtk_camera.SetPosition(*camera.position)
        vtk_camera.SetFocalPoint(*camera.focal_point)
        vtk_camera.SetViewUp(*camera.view_up)
        vtk_camera.SetViewAngle(camera.view_angle)
        vtk_camera.SetClippingRange(*clipping_range(camera, points))
        self.camera = camera
        return camera

    def render(self, pose: Pose | Mapping[str, np.ndarray] | None = None) -> np.ndarray:
        """The picture of ``pose`` (a `player.Pose`, a mapping part -> (V, 3) positions, or None
        for the current positions) as a new (H, W, 3) uint8 array, top row first."""
        if self._plotter is None:
            raise RuntimeError("the renderer is closed")
        if isinstance(pose, Pose):
            for name, rows in pose.part_slices.items():
                self._parts[name].update(pose.stacked[rows])
        elif pose is not None:
            for name, positions in pose.items():
                if name not in self._parts:
                    raise ValueError(f"the model has no part {name!r}")
                positions = np.asarray(positions, dtype=np.float32)
                if positions.shape != self._parts[name].points.shape:
                    raise ValueError(
                        f"part {name!r}: positions must be {self._parts[name].points.shape}, "
                        f"got {positions.shape}"
                    )
                self._parts[name].update(positions)
        # The window's own Render, not pyvista's Plotter.render(): that one does nothing until
        # show() has been called, and show() would reset the camera we framed.
        self._window.Render()
        width, height = self.options.size
        self._window.GetPixelData(0, 0, width - 1, height - 1, 0, self._pixels, 0)
        # OpenGL's rows run bottom to top.
        return self._to_numpy(self._pixels).reshape(height, width, 3)[::-1].copy()

    def close(self) -> None:
        if self._plotter is not None:
            self._plotter.close()
            self._plotter = None

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):  # the interpreter may be shutting down
            self.close()
