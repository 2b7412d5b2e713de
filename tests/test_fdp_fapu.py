"""FDP files (ours and Xface's), snapping, and FAPU."""

import numpy as np
import pytest
from conftest import corpus_path

import afm
from afm import FapuError, FDPError
from afm.fdp import parse_fdp_text


def grid_parts():
    """A skin plane and a small eyeball-like part, both as meshes."""
    xs, ys = np.meshgrid(np.arange(5.0), np.arange(5.0))
    skin_vertices = np.column_stack([xs.ravel(), ys.ravel(), np.zeros(25)])
    tri = []
    for i in range(4):
        for j in range(4):
            a = i * 5 + j
            tri += [[a, a + 1, a + 6], [a, a + 6, a + 5]]
    skin = afm.Part("skin", skin_vertices, tri, role="skin")
    eye = afm.Part("eye_l", [[2, 2, 1], [2.2, 2, 1], [2, 2.2, 1]], [[0, 1, 2]], role="eye_l")
    return {"skin": skin, "eye_l": eye}


def write(tmp_path, text, name="points.fdp"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_indices_positions_parts_and_comments(tmp_path):
    parts = grid_parts()
    path = write(
        tmp_path,
        "# header\n2.1 3\n3.5 1 part=eye_l  # on the eye\n\n9.3 1.1 2.05 0.0\n3.6 2.1 2.1 1.0 part=eye_l\n",
    )
    file_index = [("skin", i) for i in range(25)] + [("eye_l", i) for i in range(3)]
    resolved = afm.resolve_fdps(afm.read_fdp(path), parts, file_index)
    assert resolved.fdps == {
        "2.1": ("skin", 3),
        "3.5": ("eye_l", 1),
        "9.3": ("skin", 11),
        "3.6": ("eye_l", 0),
    }
    assert resolved.snapped["9.3"] == pytest.approx(np.hypot(0.1, 0.05))


def test_far_snap_error(tmp_path):
    parts = grid_parts()
    path = write(tmp_path, "3.5 2.0 2.0 -3.0 part=eye_l\n")
    with pytest.raises(FDPError, match=r"points\.fdp:1: 3\.5: the nearest vertex .* farther than"):
        afm.resolve_fdps(afm.read_fdp(path), parts)
    assert afm.resolve_fdps(afm.read_fdp(path), parts, max_distance=10).fdps["3.5"][0] == "eye_l"


@pytest.mark.parametrize(
    ("text", "line", "words"),
    [
        ("2.1 3\n12.1 4\n", 2, "not an MPEG-4 feature point"),
        ("2.1 3\n2.99 4\n", 2, "not an MPEG-4 feature point"),
        ("2.1 3\n2.1 4\n", 2, "given twice (first at line 1)"),
        ("2.1 x\n", 1, "vertex index"),
        ("2.1 1 2\n", 1, "found 2 value(s)"),
        ("2.1 a b c\n", 1, "expected x y z"),
        ("2.1 1 part=\n", 1, "part= needs"),
        ("2.1 3\n2.2 \u00b2\n", 2, "vertex index"),  # "²" passes str.isdigit, fails int()
        ("2.1 \u0663\n", 1, "vertex index"),  # an Arabic-Indic 3, which int() would read
        ("2.1 " + "9" * 5000 + "\n", 1, "vertex index"),  # past int()'s 4,300-digit limit
        ("2.1 2147483648\n", 1, "from 0 to 2147483647"),
        ("2.1 1e999 0 0\n", 1, "must be finite"),
    ],
)
def test_bad_fdp_lines(text, line, words):
    with pytest.raises(FDPError) as caught:
        parse_fdp_text(text, "f.fdp")
    assert caught.value.line == line and words in str(caught.value)


def test_out_of_range_and_unknown_part(tmp_path):
    parts = grid_parts()
    with pytest.raises(FDPError, match=r":1: 2\.1: vertex 99 is out of range \(the mesh has 28"):
        afm.resolve_fdps(
            afm.read_fdp(write(tmp_path, "2.1 99\n")),
            parts,
            file_index=[("skin", i) for i in range(25)] + [("eye_l", i) for i in range(3)],
        )
    with pytest.raises(FDPError, match="part 'eye_l' has 3"):
        afm.resolve_fdps(afm.read_fdp(write(tmp_path, "3.5 7 part=eye_l\n")), parts)
    with pytest.raises(FDPError, match="no part named 'hat'"):
        afm.resolve_fdps(afm.read_fdp(write(tmp_path, "3.5 0 part=hat\n")), parts)


def test_write_then_read(tmp_path):
    fdps = {"2.1": ("skin", 3), "3.5": ("eye_l", 1), "11.1": ("skin", 20)}
    path = tmp_path / "out.fdp"
    afm.write_fdp(fdps, path, header="made in a test")
    assert afm.resolve_fdps(afm.read_fdp(path), grid_parts()).fdps == fdps
    assert path.read_text().splitlines()[1].startswith("2.1 ")


XFACE = """<?xml version="1.0"?>
<xfdp>
 <head><file version="0.2"/><fapu ES0="69" IRISD0="16" ENS0="51" MNS0="30" MW0="50"/></head>
 <source>
  <fdp name="2.1" index="3" affects="skin"><indices>1 2 3</indices><influence fap="2" type="RaisedCosInfluenceSph" weight="1"/></fdp>
  <fdp name="3.5" index="2" affects="eye_l"/>
 </source>
</xfdp>
"""


def test_xface_fdp(tmp_path):
    fdp = afm.read_fdp(write(tmp_path, XFACE, "alice.fdp"))
    assert fdp.fapu == {"ES0": 69, "IRISD0": 16, "ENS0": 51, "MNS0": 30, "MW0": 50}
    assert afm.resolve_fdps(fdp, grid_parts()).fdps == {"2.1": ("skin", 3), "3.5": ("eye_l", 2)}
    assert afm.Fapu.from_dict(fdp.fapu).MW0 == 50
    with pytest.raises(FDPError, match="not a readable XML"):
        afm.read_fdp(write(tmp_path, "<xfdp><fdp", "broken.fdp"))


@pytest.mark.parametrize(
    ("element", "words"),
    [
        ('<fdp name="3.5" index="\u00b2"/>', "vertex index"),  # passes str.isdigit, fails int()
        ('<fdp name="3.5" index="' + "9" * 5000 + '"/>', "vertex index"),
        ('<fdp name="3.5"/>', "vertex index"),
        ('<fdp name="2.1" index="4"/>', "given twice (first at line 3)"),
        ('<fdp name="12.1" index="4"/>', "not an MPEG-4 feature point"),
        ('<fapu MW0="nan"/>', "finite numbers"),
        ('<fapu MW0="wide"/>', "finite numbers"),
        ("<fdp", "not a readable XML file"),
    ],
)
def test_bad_xface_elements_name_file_and_line(tmp_path, element, words):
    text = f'<?xml version="1.0"?>\n<xfdp>\n <fdp name="2.1" index="3"/>\n {element}\n</xfdp>\n'
    with pytest.raises(FDPError) as caught:
        afm.read_fdp(write(tmp_path, text, "x.fdp"))
    assert words in str(caught.value) and caught.value.filename.endswith("x.fdp")
    assert caught.value.line == (5 if element == "<fdp" else 4)


def test_fapu_measured_and_missing_points_listed():
    points = {
        "3.1": np.array([30, 40, 0]),
        "3.3": np.array([30, 29, 0]),
        "3.5": np.array([31.5, 35, 0]),
        "3.6": np.array([-31.5, 35, 0]),
        "9.15": np.array([0, 0, 0]),
        "2.2": np.array([0, -25, 0]),
        "8.3": np.array([25, -26, 0]),
        "8.4": np.array([-25, -26, 0]),
    }
    fapu = afm.measure_fapu(points)
    assert (fapu.IRISD0, fapu.ES0, fapu.ENS0, fapu.MNS0, fapu.MW0) == (11, 63, 35, 25, 50)
    assert fapu.unit("open_jaw") == pytest.approx(25 / 1024)
    assert fapu.unit("head_yaw") == 1e-5
    with pytest.raises(
        FapuError, match="MW0 needs 8.3, 8.4; ENS0 needs 9.15|ENS0 needs 9.15.*MW0 needs 8.3, 8.4"
    ):
        afm.measure_fapu({k: v for k, v in points.items() if k not in ("8.3", "8.4", "9.15")})
    mirrored = {k: v * np.array([-1, 1, 1]) for k, v in points.items()}
    with pytest.raises(FapuError, match="mirrored"):
        afm.measure_fapu(mirrored)


def test_candide3_feature_points_and_fapu():
    mesh = afm.read_mesh(corpus_path("faces", "candide3", "candide3.obj"))
    fdp = afm.read_fdp(corpus_path("faces", "candide3", "candide3.fdp"))
    resolved = afm.resolve_fdps(fdp, mesh.parts, mesh.file_index)
    assert len(resolved.fdps) == 67
    (name,) = mesh.parts
    positions = {p: mesh.parts[name].vertices[i] for p, (_, i) in resolved.fdps.items()}
    fapu = afm.measure_fapu(positions)
    # the .fdp header states MW0=0.492, MNS0=0.196 (vertex points, so equal after snapping)
    assert abs(fapu.MW0 - 0.492) < 1e-6
    assert abs(fapu.MNS0 - 0.196) < 1e-6


@pytest.mark.parametrize("encoding", ["utf-16", "utf-16-le", "utf-16-be"])
def test_utf16_files_are_named_as_such(tmp_path, encoding):
    path = tmp_path / "wide.fdp"
    path.write_bytes("2.1 3\n3.5 1 part=eye_l\n".encode(encoding))
    with pytest.raises(FDPError, match="UTF-16 text or a binary file.*save it as UTF-8"):
        afm.read_fdp(path)
