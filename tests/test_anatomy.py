"""The anatomical model (paper section 3) on CANDIDE-3 and on the project's own head."""

import numpy as np
import pytest
from anatomies import (
    candide_anatomy,
    candide_inputs,
    displacement,
    head_anatomy,
    head_inputs,
    hurried_anatomy,
)

import afm
from afm.builder import JawPose, MissingFeaturePoints, build_anatomy
from afm.builder.solver import spring_forces, volume_terms
from afm.builder.tissue import SKULL

FACES = {"candide3": candide_anatomy, "head": head_anatomy}


@pytest.fixture(params=sorted(FACES))
def face(request):
    return FACES[request.param]()


@pytest.mark.slow
def test_lattice_at_rest_is_in_equilibrium(face):
    anatomy, _ = face
    x = anatomy.layers.positions
    springs, tets = anatomy.springs, anatomy.tets
    forces, _, _ = spring_forces(
        x, springs.pairs, springs.rest, springs.stiffness, anatomy.params.layers, False
    )
    volume, energy = volume_terms(x, tets.nodes, tets.rest, tets.modulus)
    assert np.abs(forces).max() < 1e-9 * anatomy.force_scale
    assert np.abs(volume).max() < 1e-9 * anatomy.force_scale and energy < 1e-12
    assert len(anatomy.inside_skull(x)) == 0 and len(anatomy.inside_eyes(x)) == 0
    assert len(anatomy.muscles) == 25


@pytest.mark.slow
def test_zygomaticus_major_pulls_the_left_corner_up_to_the_cheek_bone(face):
    anatomy, vertex_of = face
    mw = anatomy.fapu.MW0
    moved = anatomy.solve({"zygomaticus_major_l": 0.6})
    stats = anatomy.last_stats
    assert (
        stats.converged
        and stats.residual < anatomy.params.solver.force_tolerance * anatomy.force_scale
    )
    d = displacement(anatomy, moved)
    corner = d[vertex_of["8.3"]]
    assert corner[1] > 0.02 * mw  # up
    towards = anatomy.skin.vertices[vertex_of["5.3"]] - anatomy.skin.vertices[vertex_of["8.3"]]
    assert corner @ towards / (np.linalg.norm(corner) * np.linalg.norm(towards)) > 0.7
    # The right half stays still. The lips are one ring of free tissue, so the right corner
    # follows a little; the rest of the right half, away from the lips, does not move.
    mouth = 0.5 * (
        anatomy.skin.vertices[vertex_of["8.3"]] + anatomy.skin.vertices[vertex_of["8.4"]]
    )
    right = (anatomy.skin.vertices[:, 0] < -0.25 * mw) & (
        np.linalg.norm(anatomy.skin.vertices - mouth, axis=1) > mw
    )
    assert np.linalg.norm(d[right], axis=1).max() < 0.02 * mw
    assert np.linalg.norm(d[vertex_of["8.4"]]) < 0.25 * np.linalg.norm(corner)


@pytest.mark.slow
def test_opening_the_jaw_moves_the_chin_down_and_not_the_forehead(face):
    anatomy, vertex_of = face
    mw = anatomy.fapu.MW0
    moved = anatomy.solve(jaw=JawPose(open=0.15))
    assert anatomy.last_stats.converged
    d = displacement(anatomy, moved)
    assert d[vertex_of["2.1"], 1] < -0.03 * mw
    forehead = [vertex_of[p] for p in ("11.1", "4.1", "4.2", "4.3", "4.4") if p in vertex_of]
    assert np.linalg.norm(d[forehead], axis=1).max() < 0.005 * mw
    # The lips part: the lower lip goes down with the jaw, the upper one stays.
    assert d[vertex_of["2.3"], 1] - d[vertex_of["2.2"], 1] < -0.03 * mw


@pytest.mark.slow
def test_no_skin_node_ends_inside_the_skull_or_an_eyeball():
    anatomy, _ = head_anatomy()
    assert anatomy.eyes, "the head has eyeballs"
    tolerance = 1e-3 * anatomy.fapu.MW0
    for contractions, jaw in (
        ({"orbicularis_oculi_l": 1.0}, None),
        ({"corrugator_l": 0.8, "frontalis_major_l": 0.8}, None),
        ({"zygomaticus_major_l": 0.6, "risorius_l": 0.6}, JawPose(open=0.1)),
    ):
        x = anatomy.solve_nodes(contractions, jaw)
        assert len(anatomy.inside_skull(x, tolerance, jaw)) == 0
        assert len(anatomy.inside_eyes(x, tolerance)) == 0


@pytest.mark.slow
def test_the_eyelid_closes_over_the_eyeball():
    anatomy, vertex_of = head_anatomy()
    moved = {}
    for contraction in (0.35, 1.0):
        d = displacement(anatomy, anatomy.solve({"orbicularis_oculi_l": contraction}))
        # the sphincter's pull fades at its epicentre, so the solve settles instead of chattering
        assert anatomy.last_stats.converged, contraction
        assert d[vertex_of["3.1"], 1] < 0  # upper lid down
        assert d[vertex_of["3.3"], 1] > 0  # lower lid up
        moved[contraction] = -d[vertex_of["3.1"], 1]
    assert moved[1.0] > moved[0.35] > 0.05 * anatomy.fapu.IRISD0  # more contraction, more closing


@pytest.mark.slow
@pytest.mark.parametrize("muscle", ["frontalis_major_l", "orbicularis_oris", "risorius_r"])
def test_adaptive_solve_matches_the_full_solve(face, muscle):
    anatomy, _ = face
    adaptive = anatomy.solve({muscle: 0.6})
    assert anatomy.last_stats.dynamic_nodes <= len(anatomy.soft_nodes)
    full = anatomy.solve({muscle: 0.6}, adaptive=False)
    assert anatomy.last_stats.dynamic_nodes == len(anatomy.soft_nodes)
    largest = np.linalg.norm(full - anatomy.skin.vertices, axis=1).max()
    assert largest > 0.01 * anatomy.fapu.MW0
    # the stated tolerance: within 4% of the largest displacement (the static rim of the dynamic
    # set, nodes the full solve moves by less than 1% of the largest move, makes the difference;
    # measured 1.1-3.3% on these faces)
    assert np.linalg.norm(adaptive - full, axis=1).max() < 0.04 * largest


@pytest.mark.slow
@pytest.mark.parametrize("motion", ["open", "thrust", "shift"])
def test_adaptive_jaw_solve_matches_the_full_solve(face, motion):
    # the jaw's dynamic set takes in the waves of all three of its motions (with opening's alone,
    # a shift was 30% off on the 500-vertex head)
    anatomy, _ = face
    amount = {"open": 0.15, "thrust": 0.2 * anatomy.fapu.MW0, "shift": 0.2 * anatomy.fapu.MW0}
    jaw = JawPose(**{motion: amount[motion]})
    adaptive = anatomy.solve({}, jaw)
    # on the 401-vertex CANDIDE-3 the jaw's wave reaches every node; on the head it does not
    small = len(anatomy.skin.vertices) < 500
    assert anatomy.last_stats.dynamic_nodes <= len(anatomy.soft_nodes)
    assert small or anatomy.last_stats.dynamic_nodes < len(anatomy.soft_nodes)
    full = anatomy.solve({}, jaw, adaptive=False)
    largest = np.linalg.norm(full - anatomy.skin.vertices, axis=1).max()
    assert np.linalg.norm(adaptive - full, axis=1).max() < 0.04 * largest


def test_preprocessing_does_not_depend_on_what_was_solved_before():
    # A whole-lattice solve leaves factorisations behind; the dynamic sets and calibrations made
    # after it are those of the rest state all the same (they once used the solve's own).
    skin, points, _ = candide_inputs()
    fresh, used = build_anatomy(skin, points), build_anatomy(skin, points)
    used.solve({}, JawPose(open=0.2), adaptive=False)
    assert np.array_equal(fresh.dynamic_set(jaw=True), used.dynamic_set(jaw=True))
    for muscle in ("zygomaticus_major_l", "risorius_r"):
        assert np.array_equal(fresh.dynamic_set(muscle), used.dynamic_set(muscle))
        assert used.calibration(muscle) == pytest.approx(fresh.calibration(muscle), rel=1e-9)


def test_a_solve_from_a_nearby_equilibrium_reaches_the_same_one_in_fewer_steps(face):
    # As a fit does: the equilibrium of 0.55, then 0.6 from it (its steps start as Newton steps).
    anatomy, _ = face
    muscle = "zygomaticus_major_l"
    anatomy.solve({muscle: 0.55})
    nearby = anatomy.last_nodes
    cold = anatomy.solve({muscle: 0.6})
    cold_steps = anatomy.last_stats.steps
    warm = anatomy.solve({muscle: 0.6}, start=nearby)
    assert anatomy.last_stats.converged and anatomy.last_stats.increments == 1  # the whole load
    assert anatomy.last_stats.steps < cold_steps
    largest = np.linalg.norm(cold - anatomy.skin.vertices, axis=1).max()
    assert np.linalg.norm(warm - cold, axis=1).max() < 0.01 * largest


def test_each_load_increment_is_the_equilibrium_of_its_fraction_of_the_load():
    anatomy = hurried_anatomy()
    contractions = {"zygomaticus_major_l": 1.0, "zygomaticus_major_r": 1.0}
    final = anatomy.solve_nodes(contractions)
    increments = anatomy.last_increments
    fractions = [f for f, _ in increments]
    assert anatomy.last_stats.converged and len(increments) == anatomy.last_stats.increments > 1
    assert fractions == sorted(fractions) and fractions[-1] == 1.0
    assert np.array_equal(increments[-1][1], final)
    rest = anatomy.layers.positions
    largest = np.linalg.norm(final - rest, axis=1).max()
    for fraction, nodes in increments[:-1]:
        alone = anatomy.solve_nodes({m: c * fraction for m, c in contractions.items()})
        assert np.linalg.norm(nodes - alone, axis=1).max() < 0.01 * largest


def test_dynamic_set_holds_the_zone_of_influence(face):
    anatomy, _ = face
    muscle = anatomy.muscles["zygomaticus_major_l"]
    assert set(muscle.nodes) <= set(anatomy.dynamic_set("zygomaticus_major_l"))


def test_missing_feature_points_are_named_with_their_muscles():
    skin, points, _ = candide_inputs()
    lacking = {k: v for k, v in points.items() if k not in ("5.3", "2.13")}
    with pytest.raises(MissingFeaturePoints) as caught:
        build_anatomy(skin, lacking)
    message = str(caught.value)
    assert "zygomaticus_major_l needs 5.3" in message and "jaw needs 2.13" in message
    anatomy = build_anatomy(skin, lacking, allow_missing=True)
    assert "zygomaticus_major_l" not in anatomy.muscles and anatomy.jaw is None
    assert "zygomaticus_major_r" in anatomy.muscles


def test_closed_lips_of_coincident_vertices_are_not_sewn():
    # CANDIDE-3's mouth is a row of coincident vertices: 2.2 and 2.3 sit at one point.
    anatomy, vertex_of = candide_anatomy()
    upper, lower = vertex_of["2.2"], vertex_of["2.3"]
    assert np.allclose(anatomy.skin.vertices[upper], anatomy.skin.vertices[lower])
    cu, cl = anatomy.columns_of_vertices[upper], anatomy.columns_of_vertices[lower]
    assert cu != cl
    w = anatomy.layers.n_columns
    columns = anatomy.springs.pairs % w
    assert not ((columns == [cu, cl]).all(axis=1) | (columns == [cl, cu]).all(axis=1)).any()


@pytest.mark.slow
def test_texture_seam_duplicates_are_welded_for_the_lattice():
    skin, points, vertex_of = candide_inputs()
    # Split the mesh along a seam: triangles on the face's left get their own copies of the
    # midline vertices, as a UV seam down the middle of the face would.
    vertices = skin.vertices.copy()
    triangles = skin.triangles.copy()
    midline = np.flatnonzero(np.abs(vertices[:, 0]) < 1e-6)
    copies = {int(v): len(vertices) + k for k, v in enumerate(midline)}
    left = vertices[triangles].mean(axis=1)[:, 0] > 0
    for t in np.flatnonzero(left):
        triangles[t] = [copies.get(int(v), int(v)) for v in triangles[t]]
    seamed = afm.Part("skin", np.concatenate([vertices, vertices[midline]]), triangles, role="skin")
    whole = build_anatomy(skin, points)
    split = build_anatomy(seamed, points)
    assert split.layers.n_columns == whole.layers.n_columns
    a = whole.solve({"orbicularis_oris": 0.6})
    b = split.solve({"orbicularis_oris": 0.6})[: len(vertices)]
    largest = np.linalg.norm(a - skin.vertices, axis=1).max()
    assert np.linalg.norm(a - b, axis=1).max() < 0.02 * largest
    # both copies of a seam vertex move together: the skin does not tear
    moved = split.solve({"orbicularis_oris": 0.6})
    original, copy = midline[0], copies[int(midline[0])]
    assert np.allclose(moved[original], moved[copy])


def test_a_part_with_several_pieces_keeps_the_chin_piece_as_skin(tmp_path):
    parts, points, _ = head_inputs()
    skin, eye = parts["skin"], parts["eye_l"]
    merged = afm.Part(
        "face",
        np.concatenate([skin.vertices, eye.vertices]),
        np.concatenate([skin.triangles, eye.triangles + len(skin.vertices)]),
    )
    afm.write_mesh([merged, parts["eye_r"]], tmp_path / "merged.obj")
    fdps = {}
    for name, position in points.items():
        part = "face" if name != "3.6" else "eye_r"
        source = merged if part == "face" else parts["eye_r"]
        index = int(np.argmin(np.linalg.norm(source.vertices - position, axis=1)))
        fdps[name] = (part, index)
    afm.write_fdp(fdps, tmp_path / "merged.fdp")
    from afm.builder.inputs import load_inputs

    inputs = load_inputs(tmp_path / "merged.obj", tmp_path / "merged.fdp")
    assert len(inputs.skin) == len(skin)
    roles = {p.role for p in inputs.parts.values()}
    assert {"skin", "eye_l", "eye_r"} <= roles
    assert inputs.fdps["3.5"][0] != "face"  # the pupil moved with its eyeball's new part


def test_anatomy_layers_lie_inside_the_skin(face):
    anatomy, _ = face
    layers = anatomy.layers
    w = layers.n_columns
    depth = np.linalg.norm(layers.positions[SKULL * w :] - layers.surface, axis=1)
    assert np.all(depth > 0) and np.all(
        depth <= 1.5 * anatomy.params.layers.skull_depth * anatomy.fapu.ES0 + 1e-9
    )


def test_a_symmetric_head_has_a_mirror_symmetric_tissue():
    """Left and right muscles of the symmetric head respond as mirror images: same dynamic sets,
    same calibration, mirrored linear responses (the prisms' tetrahedra follow the geometry)."""
    from scipy.spatial import cKDTree

    anatomy, _ = head_anatomy()
    positions = anatomy.layers.positions
    distance, mirror = cKDTree(positions).query(positions * np.array([-1.0, 1.0, 1.0]))
    assert distance.max() < 1e-6 * anatomy.fapu.MW0
    for muscle in ("frontalis_inner", "zygomaticus_major", "orbicularis_oculi"):
        left, right = muscle + "_l", muscle + "_r"
        assert sorted(mirror[anatomy.dynamic_set(left)]) == sorted(anatomy.dynamic_set(right))
        assert anatomy.calibration(left) == pytest.approx(anatomy.calibration(right), rel=1e-9)
        response_l = anatomy.linear_response({left: 1.0}, JawPose())
        response_r = anatomy.linear_response({right: 1.0}, JawPose())
        flipped = response_l[mirror] * np.array([-1.0, 1.0, 1.0])
        assert np.abs(flipped - response_r).max() < 1e-9 * np.abs(response_l).max()


def test_a_raised_brow_does_not_lift_the_lids_off_the_eye():
    # the lids' margins slide on the eyeball (skull.EyeTether); without the tether the brow's
    # frontalis pulled the upper lid's margin millimetres off the eye, onto the dark socket
    anatomy, _ = head_anatomy()
    tether = anatomy.lid_tether
    assert tether is not None and len(tether.nodes) > 0
    anatomy.solve({"frontalis_major_l": 0.6})
    assert anatomy.last_stats.converged
    x = anatomy.last_nodes
    off = np.linalg.norm(x[tether.nodes] - tether.centres, axis=1) - tether.radii
    assert off.max() < 0.01 * anatomy.fapu.MW0
    # and the tether pulls only outwards: the lids close over the eye as before
    anatomy.solve({"orbicularis_oculi_l": 0.5})
    assert anatomy.last_stats.converged
