"""Roles for the pieces of an artist's mesh: by feature point, by name, by where they are."""

import numpy as np
import pytest

import afm
from afm.builder.inputs import load_inputs
from afm.builder.pieces import role_from_name
from afm.head import generate_head


@pytest.mark.parametrize(
    ("name", "role"),
    [
        ("helper-upper-teeth", "teeth_upper"),
        ("helper-lower-teeth", "teeth_lower"),
        ("Teeth_Low", "teeth_lower"),
        ("TeethTop", "teeth_upper"),
        ("teeth", "teeth"),
        ("EyeL", "eye_l"),
        ("eye.R", "eye_r"),
        ("helper-l-eye", "eye_l"),
        ("Eyeball", "eye"),
        ("helper-l-eyelashes-1", None),
        ("tongue_geo", "tongue"),
        ("eyebrows", None),
        ("body", None),
    ],
)
def test_a_part_name_says_its_role(name, role):
    assert role_from_name(name) == role


def _one_group_head(tmp_path, split_lower_teeth: int = 0):
    """The procedural head written as ONE part holding every piece, with skin FDPs only: the
    eyes, teeth and tongue must be found by where they are."""
    head = generate_head(vertices=600)
    pieces = [
        head.parts[n] for n in ("skin", "eye_l", "eye_r", "teeth_upper", "teeth_lower", "tongue")
    ]
    if split_lower_teeth:
        lower = head.parts["teeth_lower"]
        # cut the lower row into separate pieces across x, as an artist models each tooth
        x = lower.vertices[lower.triangles].mean(axis=1)[:, 0]
        edges = np.quantile(x, np.linspace(0, 1, split_lower_teeth + 1))
        label = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, split_lower_teeth - 1)
        cut = []
        for k in range(split_lower_teeth):
            chosen = lower.triangles[label == k]
            used = np.unique(chosen)
            index = np.full(len(lower.vertices), -1)
            index[used] = np.arange(len(used))
            tooth = lower.vertices[used]
            tooth = tooth.mean(axis=0) + 0.9 * (tooth - tooth.mean(axis=0))  # apart, not welded
            cut.append(afm.Part("t", tooth, index[chosen]))
        pieces = pieces[:4] + cut + pieces[5:]
    offsets = np.cumsum([0] + [len(p.vertices) for p in pieces])
    merged = afm.Part(
        "head",
        np.concatenate([p.vertices for p in pieces]),
        np.concatenate([p.triangles + o for p, o in zip(pieces, offsets, strict=False)]),
    )
    afm.write_mesh([merged], tmp_path / "one.obj")
    skin_fdps = {n: ("head", i) for n, (p, i) in head.fdps.items() if p == "skin"}
    afm.write_fdp(skin_fdps, tmp_path / "one.fdp")
    return tmp_path / "one.obj", tmp_path / "one.fdp", head


def _load(obj, fdp, head):
    # FAPU given: without 3.5 and 3.6 (on the eyes, which are what is to be found) they cannot
    # be measured
    points = {n: head.parts[p].vertices[i].astype(float) for n, (p, i) in head.fdps.items()}
    return load_inputs(obj, fdp, fapu=afm.measure_fapu(points))


def test_pieces_of_one_group_get_their_roles_from_where_they_are(tmp_path):
    obj, fdp, head = _one_group_head(tmp_path)
    inputs = _load(obj, fdp, head)
    roles = {p.role: p for p in inputs.parts.values()}
    assert set(roles) == {"skin", "eye_l", "eye_r", "teeth_upper", "teeth_lower", "tongue"}
    for role in ("eye_l", "eye_r", "teeth_upper", "teeth_lower", "tongue"):
        assert len(roles[role].vertices) == len(head.parts[role].vertices), role
        np.testing.assert_allclose(
            np.sort(roles[role].vertices, axis=0), np.sort(head.parts[role].vertices, axis=0)
        )
    assert any("eye_l:" in n and "round piece under the lids" in n for n in inputs.notes)
    assert any("teeth_lower:" in n and "below the bite" in n for n in inputs.notes)
    for role, part in roles.items():  # each found piece looks as its role does, not as "other"
        assert part.material == afm.Material.for_role(role), role


def test_a_part_looks_as_its_role_unless_given_a_material():
    triangle = (np.eye(3), [[0, 1, 2]])
    plain = afm.Part("p", *triangle)
    assert plain.material == afm.Material.for_role("other") and plain.given_material is None
    plain.role = "teeth_upper"  # the builder finds a part's role after the mesh is read
    assert plain.material == afm.Material.for_role("teeth_upper")
    assert plain.copy(role="tongue").material == afm.Material.for_role("tongue")
    red = afm.Material(color=(1.0, 0.0, 0.0))
    artist = afm.Part("a", *triangle, material=red)
    artist.role = "skin"
    assert artist.material is red and artist.copy(role="tongue").material is red
    with pytest.raises(ValueError, match="role must be one of"):
        plain.role = "hair"


def test_separate_teeth_become_one_row_that_rides_the_jaw(tmp_path):
    obj, fdp, head = _one_group_head(tmp_path, split_lower_teeth=7)
    inputs = _load(obj, fdp, head)
    (lower,) = [p for p in inputs.parts.values() if p.role == "teeth_lower"]
    assert len(lower.vertices) >= len(head.parts["teeth_lower"].vertices)
    assert len(afm.topology.components(len(lower.welded.vertices), lower.welded.triangles)) > 0
    (note,) = [n for n in inputs.notes if n.startswith("teeth_lower:")]
    assert note.count("below the bite") == 7  # every piece named in the summary
    assert [p.role for p in inputs.parts.values()].count("teeth_lower") == 1


def test_feature_points_follow_their_vertex_into_the_merged_part(tmp_path):
    obj, fdp, head = _one_group_head(tmp_path)
    inputs = _load(obj, fdp, head)
    for name, (part, index) in inputs.fdps.items():
        expected = head.parts["skin"].vertices[head.fdps[name][1]]
        np.testing.assert_allclose(inputs.parts[part].vertices[index], expected, err_msg=name)


@pytest.mark.slow
def test_afm_points_draws_every_feature_point(tmp_path):
    from click.testing import CliRunner
    from rendermodels import read_image, require_backend

    from afm.cli import main

    require_backend()
    head = generate_head(vertices=600)
    parts = [afm.Part(n, p.vertices, p.triangles, role=n) for n, p in head.parts.items()]
    afm.write_mesh(parts, tmp_path / "h.obj")
    afm.write_fdp(head.fdps, tmp_path / "h.fdp")
    out = tmp_path / "points.png"
    result = CliRunner().invoke(
        main, ["points", str(tmp_path / "h.obj"), str(tmp_path / "h.fdp"), "-o", str(out)]
    )
    assert result.exit_code == 0, result.output
    assert f"{len(head.fdps)} feature points" in result.output
    image = read_image(out)
    assert image.shape == (900, 1600, 3)
    # the labels are in their groups' colours: the lips' red is there
    red = (image[..., 0] > 200) & (image[..., 1] < 120) & (image[..., 2] < 110)
    assert red.sum() > 50
    bad = CliRunner().invoke(
        main, ["points", str(tmp_path / "h.obj"), str(tmp_path / "h.fdp"), "-o", "x.jpg"]
    )
    assert bad.exit_code == 2 and "PNG" in bad.output
