"""Offscreen rendering: the backend probe, normals, cameras, looks, and pictures that change
where the face moves. Pictures are compared against thresholds, never against stored images."""

from __future__ import annotations

import numpy as np
import pytest
from rendermodels import JAW_REFERENCE, require_backend, sphere_model

import afm
import player
from afm.topology import vertex_normals
from player import backend
from player.cameras import (
    CAMERA_NAMES,
    DIRECTIONS,
    Camera,
    frame_camera,
    framing_region,
    parse_camera,
)
from player.render import RenderOptions, SmoothNormals, eye_colors, hidden_side, parse_color

SIZE = (160, 120)
BACKGROUND = (0.0, 0.0, 0.0)


@pytest.fixture(scope="module")
def model():
    return sphere_model()


@pytest.fixture(scope="module")
def renderer(model):
    require_backend()
    from player.render import Renderer

    with Renderer(model, size=SIZE, background=BACKGROUND) as r:
        yield r


def changed(a: np.ndarray, b: np.ndarray, threshold: int = 12) -> np.ndarray:
    """(H, W) pixels whose colour differs by more than ``threshold`` in some channel."""
    return np.abs(a.astype(np.int16) - b.astype(np.int16)).max(axis=2) > threshold


def not_background(image: np.ndarray) -> np.ndarray:
    return image.max(axis=2) > 8


# -- the backend -----------------------------------------------------------------------------


def test_probe_finds_a_backend():
    found = require_backend()
    assert found.name in backend.WINDOW_CLASSES
    assert found.window_class == backend.WINDOW_CLASSES[found.name]


def test_no_backend_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(backend, "probe", lambda name, timeout=0: (False, "crashed (signal 11)"))
    monkeypatch.setattr(backend, "_cache", {})
    with pytest.raises(backend.BackendError) as caught:
        backend.find_backend()
    message = str(caught.value)
    assert "libegl1 libegl-mesa0 libgl1-mesa-dri" in message and "libosmesa6" in message
    assert "egl: crashed" in message and "\n" not in message


def test_a_crashing_probe_is_reported_not_fatal(monkeypatch):
    monkeypatch.setattr(backend, "_PROBE", "import os; os.abort()")
    works, why = backend.probe("egl", timeout=30)
    assert not works and "signal" in why


def test_candidates(monkeypatch):
    monkeypatch.delenv("AFMPLAY_BACKEND", raising=False)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.setattr(backend, "_has_osmesa", lambda: False)
    assert backend.candidates() == ["egl"]  # never OSMesa without libOSMesa: it segfaults
    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setattr(backend, "_has_osmesa", lambda: True)
    assert backend.candidates() == ["egl", "osmesa", "x"]
    monkeypatch.setenv("AFMPLAY_BACKEND", "osmesa")
    assert backend.candidates() == ["osmesa"]
    monkeypatch.setenv("AFMPLAY_BACKEND", "vulkan")
    with pytest.raises(backend.BackendError, match="AFMPLAY_BACKEND"):
        backend.candidates()


def test_use_backend_sets_the_window_class(monkeypatch):
    found = require_backend()
    monkeypatch.setenv("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")  # restored afterwards
    assert backend.use_backend() == found
    import os

    assert os.environ["VTK_DEFAULT_OPENGL_WINDOW"] == found.window_class


# -- pure parts: normals, cameras, colours ----------------------------------------------------


def test_normals_match_area_weighted_normals(model):
    skin = model.skin
    moved = skin.vertices * np.array([1.3, 0.8, 1.0], np.float32)
    out = np.empty_like(moved)
    SmoothNormals(skin)(moved, out)
    np.testing.assert_allclose(out, vertex_normals(moved, skin.triangles), atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, atol=1e-5)


def test_normals_ignore_uv_seams():
    # Two triangles sharing an edge, with the shared vertices duplicated (as a UV seam does).
    vertices = np.array(
        [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.5]], np.float32
    )
    part = afm.Part("p", vertices, np.array([[0, 1, 2], [3, 5, 4]]))
    out = np.empty_like(vertices)
    SmoothNormals(part)(vertices, out)
    np.testing.assert_allclose(out[1], out[3], atol=1e-6)
    np.testing.assert_allclose(out[2], out[4], atol=1e-6)
    assert not np.allclose(out[0], out[5])


def test_hidden_sides(model):
    skin = model.skin
    assert hidden_side(skin) == "back"
    assert hidden_side(skin.copy(triangles=skin.triangles[:, ::-1])) == "front"  # inside out
    upper = skin.triangles[skin.vertices[skin.triangles].mean(axis=1)[:, 1] > 0]
    assert hidden_side(afm.Part("cap", skin.vertices, upper)) is None  # open: both sides show
    mixed = skin.triangles.copy()
    mixed[::7] = mixed[::7, ::-1]
    assert hidden_side(skin.copy(triangles=mixed)) is None  # inconsistent winding


@pytest.mark.slow
def test_an_inside_out_model_looks_the_same(model, renderer):
    require_backend()
    from player.render import Renderer

    parts = [p.copy(triangles=p.triangles[:, ::-1]) for p in model.parts.values()]
    flipped = afm.AnimatableFaceModel(parts, model.fdps, model.fapu)
    with Renderer(flipped, size=SIZE, background=BACKGROUND) as r:
        image = r.render()
    plain = renderer.render(player.Animator.live(model).push({}))
    assert changed(plain, image).mean() < 0.01


def test_named_cameras_sit_where_their_names_say(model):
    points = np.concatenate([p.vertices for p in model.parts.values()])
    for name in CAMERA_NAMES:
        camera = frame_camera(name, points, None)
        direction = np.subtract(camera.position, camera.focal_point)
        direction /= np.linalg.norm(direction)
        np.testing.assert_allclose(direction, DIRECTIONS[name], atol=1e-9)
    # Left is the face's own left, +x: the left profile camera looks along -x.
    left = frame_camera("profile_left", points, None)
    assert left.position[0] > 1.0 and abs(left.position[2] - left.focal_point[2]) < 1e-9


def test_framing_follows_the_feature_points(model):
    points = model.skin.vertices
    features = np.array([model.fdp_position(n) for n in model.fdps])
    region = framing_region(points, features)
    assert np.all(region[0] >= points.min(axis=0) - 1e-6)
    assert np.all(region[1] <= points.max(axis=0) + 1e-6)
    # Too few feature points: the whole mesh, with a margin.
    whole = framing_region(points, features[:2])
    assert np.all(whole[0] < points.min(axis=0)) and np.all(whole[1] > points.max(axis=0))
    # A wider picture brings the camera no nearer than the height allows.
    tall = frame_camera("front", points, features, aspect=0.5)
    wide = frame_camera("front", points, features, aspect=2.0)
    assert tall.position[2] > wide.position[2]


def test_parse_camera():
    assert parse_camera("three_quarter_left") == "three_quarter_left"
    camera = parse_camera("0,0,5:0,0,0:0,1,0:25")
    assert camera == Camera((0, 0, 5), (0, 0, 0), (0, 1, 0), 25)
    assert parse_camera("1,2,3:0,0,0").view_up == (0.0, 1.0, 0.0)
    for bad in (
        "sideways",
        "1,2:0,0,0",
        "0,0,0:0,0,0",
        "0,0,5:0,0,0:0,0,1",
        "0,0,5:0,0,0:0,1,0:200",
    ):
        with pytest.raises(ValueError):
            parse_camera(bad)


def test_parse_color():
    assert parse_color("white") == (1.0, 1.0, 1.0)
    assert parse_color("#ff0000") == (1.0, 0.0, 0.0)
    assert parse_color("#0f0") == (0.0, 1.0, 0.0)
    assert parse_color("255,0,255") == (1.0, 0.0, 1.0)
    assert parse_color("0.5,0.5,0.5") == (0.5, 0.5, 0.5)
    for bad in ("mauve-ish", "#12", "1,2", "300,0,0"):
        with pytest.raises(ValueError, match="colour"):
            parse_color(bad)
    with pytest.raises(ValueError):
        RenderOptions(anti_aliasing="supersample")


def test_eye_colors(model):
    np.testing.assert_array_equal(eye_colors(model.parts["eye_l"]), model.parts["eye_l"].colors)
    synthetic = eye_colors(model.parts["eye_r"])
    front = np.argmax(model.parts["eye_r"].vertices[:, 2])
    back = np.argmin(model.parts["eye_r"].vertices[:, 2])
    assert synthetic[front].max() < 40  # the pupil, dark, where the eye looks (+z)
    assert synthetic[back].min() > 200  # the white of the eye


# -- pictures -------------------------------------------------------------------------------------


def test_neutral_picture_shows_the_face(renderer):
    image = renderer.render()
    assert image.shape == (SIZE[1], SIZE[0], 3) and image.dtype == np.uint8
    face = not_background(image)
    assert 0.2 < face.mean() < 0.95
    assert not face[0, 0] and not face[-1, -1]  # framed with a margin: corners are background
    np.testing.assert_array_equal(renderer.render(), image)  # the same pose, the same picture


@pytest.mark.slow
def test_picture_changes_where_the_target_moves(model, renderer):
    neutral = renderer.render(player.Animator.live(model).push({}))
    opened = renderer.render(player.Animator.live(model).push({"open_jaw": JAW_REFERENCE}))
    moved = changed(neutral, opened)
    height = moved.shape[0]
    lower, upper = moved[height // 2 :], moved[: height // 3]
    assert lower.mean() > 0.05  # the jaw's region changed
    assert upper.mean() < 0.01  # the forehead and eyes did not


def test_shading_follows_the_deformation(model, renderer):
    """Normals are recomputed: a flattened face is lit differently, not just outlined anew."""
    skin = model.skin.vertices
    flat = {"skin": skin * np.array([1.0, 1.0, 0.3], np.float32)}
    image = renderer.render(flat)
    renderer.render({"skin": skin})
    # Sample the middle of the face, inside both silhouettes.
    h, w = SIZE[1], SIZE[0]
    middle = (slice(h // 2 - 5, h // 2 + 5), slice(w // 2 - 5, w // 2 + 5))
    again = renderer.render({"skin": skin})
    assert changed(image[middle], again[middle], 3).mean() > 0.2


def test_render_checks_its_input(renderer, model):
    with pytest.raises(ValueError, match="no part"):
        renderer.render({"hair": np.zeros((3, 3))})
    with pytest.raises(ValueError, match="positions must be"):
        renderer.render({"skin": np.zeros((3, 3))})


def test_the_left_profile_shows_the_left_eye(model):
    """Paint eye_l (at +x, the face's own left) green: the left views show it, the right don't."""
    require_backend()
    from player.render import Renderer

    parts = list(model.parts.values())
    green_eye = parts[1].copy(colors=np.tile([0, 200, 0], (len(parts[1]), 1)))
    painted = afm.AnimatableFaceModel([parts[0], green_eye, parts[2]], model.fdps, model.fapu)

    def green(image):
        r, g, b = (image[..., k].astype(int) for k in range(3))
        return (g > r + 25) & (g > b + 25)

    seen = {}
    with Renderer(painted, size=SIZE, background=BACKGROUND) as r:
        for name in ("profile_left", "three_quarter_left", "front", "profile_right"):
            r.set_camera(name)
            seen[name] = green(r.render())
    assert seen["profile_left"].sum() > 20 and seen["three_quarter_left"].sum() > 20
    assert seen["profile_right"].sum() == 0
    # From the front, the face's left is on the picture's right.
    assert np.nonzero(seen["front"])[1].mean() > SIZE[0] / 2


def test_explicit_camera(model, renderer):
    renderer.set_camera(Camera((0.0, 0.0, 30.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 20.0))
    far = renderer.render()
    renderer.set_camera("front")
    near = renderer.render()
    assert not_background(far).mean() < 0.3 * not_background(near).mean()


def test_texture_from_uvs(model):
    require_backend()
    from player.render import Renderer

    skin = model.skin
    v = skin.vertices
    uvs = np.stack([np.arctan2(v[:, 0], v[:, 2]) / (2 * np.pi) + 0.5, (v[:, 1] + 1) / 2], axis=1)
    texture = np.zeros((8, 8, 3), np.uint8)
    texture[:4] = (255, 0, 0)  # image top: red
    texture[4:] = (0, 0, 255)  # image bottom: blue
    part = skin.copy(uvs=uvs, material=afm.Material(texture=texture))
    textured = afm.AnimatableFaceModel([part], model.fdps, model.fapu)
    with Renderer(textured, size=SIZE, background=BACKGROUND) as r:
        image = r.render().astype(int)
    red = (image[..., 0] > image[..., 2] + 40).mean(axis=1)
    blue = (image[..., 2] > image[..., 0] + 40).mean(axis=1)
    h = SIZE[1]
    assert red[: h // 3].mean() > 0.1 and blue[: h // 3].mean() < 0.02  # top of the head: red
    assert blue[-h // 3 :].mean() > 0.1 and red[-h // 3 :].mean() < 0.02


@pytest.mark.slow
@pytest.mark.parametrize("smoothing", ["fxaa", "msaa"])
def test_anti_aliasing_smooths_only_edges(model, renderer, smoothing):
    from player.render import Renderer

    plain = renderer.render(player.Animator.live(model).push({}))
    with Renderer(model, size=SIZE, background=BACKGROUND, anti_aliasing=smoothing) as r:
        smooth = r.render()
    edges = changed(plain, smooth, 3)
    assert 0 < edges.mean() < 0.1
