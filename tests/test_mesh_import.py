"""Mesh import: OBJ parts and seams, meshio formats, components, welding, and bad files."""

import meshio
import numpy as np
import pytest
from conftest import corpus_path

import afm
from afm import MeshError
from afm.topology import boundary_loops, weld

QUAD_OBJ = """# two objects, a quad and a pentagon, UVs with a seam
o skin
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
vt 0 0
vt 1 0
vt 1 1
vt 0 1
vt 0.5 0.5
f 1/1 2/2 3/3 4/4
f 1/5 3/3 4/4
o eye_l
v 5 0 0
v 6 0 0
v 6 1 0
v 5.5 1.5 0
v 5 1 0
f 5 6 7 8 9
"""


def test_obj_objects_become_parts_and_polygons_are_triangulated(tmp_path):
    path = tmp_path / "two.obj"
    path.write_text(QUAD_OBJ)
    mesh = afm.read_mesh(path)
    assert list(mesh.parts) == ["skin", "eye_l"]
    skin, eye = mesh.parts["skin"], mesh.parts["eye_l"]
    assert len(skin.triangles) == 3 and len(eye.triangles) == 3
    # vertex 0 carries two UVs (0,0) and (0.5,0.5): split, the copy at the end
    assert len(skin) == 5 and np.array_equal(skin.vertices[4], skin.vertices[0])
    assert skin.uvs[0].tolist() == [0, 0] and skin.uvs[4].tolist() == [0.5, 0.5]
    assert any("split" in note for note in mesh.notes)
    assert eye.uvs is None
    assert mesh.vertex(5) == ("eye_l", 1)  # file vertex 6 (1-based) -> second vertex of eye_l
    assert mesh.sha256 and len(mesh.components) == 2
    # welding merges the seam copy back for topology
    assert skin.welded.merged == 1 and len(skin.welded.vertices) == 4


def test_single_object_keeps_every_vertex_in_file_order(tmp_path):
    path = tmp_path / "one.obj"
    path.write_text("v 0 0 0\nv 9 9 9\nv 1 0 0\nv 0 1 0\nf 1 3 4\nf -3 -2 -1\n")
    mesh = afm.read_mesh(path)
    part = mesh.parts["mesh"]
    assert len(part) == 4 and part.vertices[1].tolist() == [9, 9, 9]
    assert part.triangles.tolist() == [[0, 2, 3], [1, 2, 3]]  # negative indices count back


def test_vertex_colours_round_trip_through_obj(tmp_path):
    part = afm.Part(
        "eye_l",
        np.random.default_rng(0).normal(size=(10, 3)),
        [[0, 1, 2], [2, 3, 4], [4, 5, 6], [6, 7, 8], [8, 9, 0]],
        role="eye_l",
        colors=np.arange(30).reshape(10, 3).astype(np.uint8) * 8,
    )
    skin = afm.Part("skin", np.eye(3), [[0, 1, 2]], role="skin")
    path = tmp_path / "out.obj"
    afm.write_mesh([skin, part], path)
    again = afm.read_mesh(path)
    assert np.array_equal(again.parts["eye_l"].colors, part.colors)
    assert np.array_equal(again.parts["eye_l"].vertices, part.vertices)  # float32 round trip


@pytest.mark.parametrize("extension", ["ply", "stl", "off", "vtk", "vtu"])
def test_meshio_formats(tmp_path, extension):
    points = np.array(
        [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [3, 3, 3], [4, 3, 3], [4, 4, 3]], float
    )
    cells = [("triangle", np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6]]))]
    path = tmp_path / f"m.{extension}"
    meshio.write(path, meshio.Mesh(points, cells))
    mesh = afm.read_mesh(path)
    (part,) = mesh.parts.values()
    assert len(part.triangles) == 3
    assert len(mesh.components) == 2


def test_quads_from_meshio_are_triangulated(tmp_path):
    points = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    path = tmp_path / "q.vtk"
    meshio.write(path, meshio.Mesh(points, [("quad", np.array([[0, 1, 2, 3]]))]))
    assert len(afm.read_mesh(path).parts["q"].triangles) == 2


@pytest.mark.parametrize(
    ("content", "words"),
    [
        ("", "no faces"),
        ("v 0 0 0\nv 1 0 0\n", "no faces"),
        ("v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n", "NaN"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n", "only 3 are defined"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n", "at least 3"),
        ("v 0 0\n", "x y z"),
        ("v 0 0 zero\n", "v:"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n", "f:"),
    ],
)
def test_bad_obj_files_name_file_and_line(tmp_path, content, words):
    path = tmp_path / "bad.obj"
    path.write_text(content)
    with pytest.raises(MeshError) as caught:
        afm.read_mesh(path)
    assert words in str(caught.value) and "bad.obj" in str(caught.value)


def test_unreadable_and_missing_files(tmp_path):
    path = tmp_path / "junk.ply"
    path.write_bytes(b"\x00\x01garbage")
    with pytest.raises(MeshError, match="cannot read this mesh file"):
        afm.read_mesh(path)
    with pytest.raises(MeshError, match="cannot read"):
        afm.read_mesh(tmp_path / "missing.obj")


def test_weld_and_boundary_helpers():
    # two triangles sharing an edge, written with duplicated vertices (as at a seam)
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    triangles = np.array([[0, 1, 2], [3, 4, 5]])
    welded = weld(vertices, triangles)
    assert len(welded.vertices) == 4 and welded.representative.tolist() == [0, 1, 2, 1, 3, 2]
    assert welded.first.tolist() == [0, 1, 2, 4]
    (loop,) = boundary_loops(welded.triangles)
    assert sorted(loop.tolist()) == [0, 1, 2, 3]


def test_candide3_reads_with_its_unused_vertices():
    mesh = afm.read_mesh(corpus_path("faces", "candide3", "candide3.obj"))
    (part,) = mesh.parts.values()
    assert len(part) == 113 and len(part.triangles) == 184
    assert len(mesh.components) == 1


def test_meshio_says_nothing_on_the_screen_and_its_reason_is_in_the_error(tmp_path, capfd):
    path = tmp_path / "junk.off"
    path.write_text("not an OFF file\n")
    with pytest.raises(MeshError, match="Expected the first line to be `OFF`"):
        afm.read_mesh(path)
    out, err = capfd.readouterr()
    assert out == "" and err == ""


@pytest.mark.parametrize(
    ("name", "content", "words"),
    [
        # vertices and no faces: meshio gives a triangle block of no rows
        ("points.off", b"OFF\n3 0 0\n0 0 0\n1 0 0\n0 1 0\n", "no triangles"),
        # meshio reads on for ever past the end of a header cut short
        ("cut.off", b"OFF\n# made by hand\n", "OFF header is cut short"),
        ("cut.ply", b"ply\nformat ascii 1.0\ncomment made", "PLY header is cut short"),
        ("comment.ply", b"ply\nformat ascii 1.0\ncomment end_header\n", "PLY header is cut short"),
        # and believes the counts: a billion faces, a billion turns of its loop
        ("many.off", b"OFF\n3 1000000000 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", "more than a file"),
        (
            "many.ply",
            b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
            b"property float z\nelement face 999999999\nproperty list uchar int vertex_indices\n"
            b"end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
            "more than a file",
        ),
        # a coordinate float32 cannot hold: refused before numpy warns of the overflow
        ("far.off", b"OFF\n3 1 0\n0 0 0\n1e39 0 0\n0 1 0\n3 0 1 2\n", "beyond float32"),
    ],
)
def test_off_and_ply_files_meshio_cannot_handle_are_mesh_errors(tmp_path, name, content, words):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(MeshError, match=words):
        afm.read_mesh(path)


def test_obj_coordinates_beyond_float32_are_refused_without_a_warning(tmp_path, recwarn):
    path = tmp_path / "far.obj"
    path.write_text("v 0 0 0\nv 1e39 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(MeshError, match="vertex 2 has a NaN or infinite coordinate, or one beyond"):
        afm.read_mesh(path)
    assert not recwarn.list


def test_a_ply_face_of_two_corners_is_a_mesh_error(tmp_path):
    # meshio gives it as a "triangle" block of two columns beside the real triangles
    path = tmp_path / "two.ply"
    path.write_text(
        "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
        "property float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n"
        "0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1\n3 0 2 3\n"
    )
    with pytest.raises(MeshError, match="a face needs at least 3"):
        afm.read_mesh(path)


def test_texture_coordinates_beyond_float32_are_refused(tmp_path):
    path = tmp_path / "uv.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt nan 1\nvt 1e39 0\nf 1/1 2/2 3/3\n")
    with pytest.raises(MeshError, match="texture coordinate 2 has a NaN"):
        afm.read_mesh(path)


def test_a_bare_assert_in_meshio_still_says_something(tmp_path):
    path = tmp_path / "nameless.ply"  # a property without a name trips an assert in meshio
    path.write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float\nend_header\n")
    with pytest.raises(MeshError, match=r"meshio failed \(AssertionError\)"):
        afm.read_mesh(path)
