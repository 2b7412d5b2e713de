"""afm build: FAP-accurate targets out of the simulation, on our head and on CANDIDE-3."""

import json
from functools import cache

import numpy as np
import pytest
from anatomies import candide_inputs, head_inputs, hurried_anatomy
from click.testing import CliRunner
from conftest import corpus_files

import afm
import fapstream
import player
from afm.builder import synthesis
from afm.builder.inputs import BuildInputs, load_inputs, skin_problems
from afm.builder.mapping import FAP_ACTIONS, Configuration
from afm.builder.synthesis import (
    FIT_ROUNDS,
    Synthesizer,
    _close_enough,
    _high_level_target,
    _HighLevelTask,
    max_angle,
    synthesize,
)
from afm.cli import main

PAIRS = ((6, 7), (31, 32))
FAPS = [3, 6, 7, 19, 31, 32]


def head_build_inputs(vertices: int = 600) -> BuildInputs:
    parts, points, _ = head_inputs(vertices)
    fdps = {}
    for name, position in points.items():
        for part_name, part in parts.items():
            distance = np.linalg.norm(part.vertices - position, axis=1)
            if distance.min() < 1e-6:
                fdps[name] = (part_name, int(np.argmin(distance)))
                break
    fapu = afm.measure_fapu(points)
    return BuildInputs({n: p.copy() for n, p in parts.items()}, fdps, fapu, "head", "test")


@cache
def head_build():
    return synthesize(head_build_inputs(), faps=FAPS, high_level=False)


@cache
def candide_build():
    skin, points, vertex_of = candide_inputs()
    inputs = BuildInputs(
        {"skin": skin.copy()},
        {n: ("skin", i) for n, i in vertex_of.items()},
        afm.measure_fapu(points),
        "candide3",
        "test",
    )
    return synthesize(inputs, faps=[3, 31], high_level=True)


@pytest.fixture(params=["head", "candide3"])
def build(request):
    return head_build() if request.param == "head" else candide_build()


@pytest.mark.slow
def test_worker_processes_build_the_same_model_as_one_process():
    # Each target starts from the same state of the anatomy, so how many workers built which
    # targets does not show in the result (FAP 19 has two keys, 6 one and a left-out direction).
    one = synthesize(head_build_inputs(500), faps=[6, 19], high_level=False, jobs=1)
    two = synthesize(head_build_inputs(500), faps=[6, 19], high_level=False, jobs=2)
    (model_a, report_a), (model_b, report_b) = one, two
    assert [k.supported for k in report_a.keys] == [k.supported for k in report_b.keys]
    assert [k.reference for k in report_a.keys] == [k.reference for k in report_b.keys]
    assert model_a.fap_targets.keys() == model_b.fap_targets.keys()
    for number, keys in model_a.fap_targets.items():
        for key_a, key_b in zip(keys, model_b.fap_targets[number], strict=True):
            (a,), (b,) = key_a.displacements.values(), key_b.displacements.values()
            np.testing.assert_array_equal(a.indices, b.indices)
            np.testing.assert_array_equal(a.deltas, b.deltas)


def test_a_move_is_close_enough_within_a_few_degrees_and_a_tenth_of_the_target():
    target = np.array([0.0, -2.0, 0.0])
    turned = np.array([np.sin(np.radians(2)), -np.cos(np.radians(2)), 0.0])
    assert _close_enough(0.95 * 2 * turned, target)
    assert not _close_enough(0.8 * target, target)  # too short
    assert not _close_enough(1.2 * target, target)  # too long
    assert not _close_enough(np.array([0.2, -2.0, 0.0]), target)  # 5.7 degrees off
    assert not _close_enough(-target, target)


def test_a_fit_ends_as_soon_as_its_move_is_close_enough():
    # The jaw's opening and shift and the lip protrusion are easy keys: the fit should not spend
    # its every round on them.
    inputs = head_build_inputs(500)
    synth = Synthesizer(inputs.anatomy())
    solves = []
    solve = synth.solve
    synth.solve = lambda *args, **kwargs: solves.append(args) or solve(*args, **kwargs)
    for number in (3, 15, 17):
        fap, action = fapstream.FAPS[number], FAP_ACTIONS[number]
        vertex = inputs.fdps[fap.feature_point][1]
        target = action.reference * synth.anatomy.fapu.unit(number) * np.asarray(fap.direction)
        solves.clear()
        fit = synth.fit(vertex, target, action.positive)
        assert _close_enough(fit.field[vertex], target), number
        assert len(solves) < FIT_ROUNDS, number
        assert synth.anatomy.last_stats.converged


@pytest.mark.slow
def test_supported_keys_move_their_point_as_the_fap_says(build):
    model, report = build
    supported = [k for k in report.keys if k.supported]
    assert supported, "at least some keys are built"
    for key in supported:
        # the move along the FAP's direction is the key's reference value (to the unit); the
        # whole move is longer by the angle off it
        along = key.ratio * np.cos(np.radians(key.angle))
        assert along == pytest.approx(1.0, abs=0.05), key
        assert key.angle <= max_angle(key.fap), key
        assert abs(key.reference) >= abs(key.requested_reference) / 3
        assert any(key.muscles.values()) or any(key.jaw.values()), key  # not guides alone
    # every key in the model is one the report vouches for
    for number, keys in model.fap_targets.items():
        vouched = {k.reference for k in report.keys if k.fap == number and k.supported}
        assert {k.reference for k in keys} == vouched


@pytest.mark.slow
def test_targets_do_not_turn_triangles_or_enter_bone_or_eyes(build):
    _, report = build
    for key in report.keys:
        if key.supported:
            assert key.inverted_triangles == 0, key
            assert key.inside_skull == 0 and key.inside_eyes == 0, key
    for target in report.high_level:
        assert target["inverted_triangles"] == 0 and target["inside_skull"] == 0, target


@pytest.mark.slow
def test_a_direction_that_only_guide_forces_move_is_left_out():
    # On our head the orbicularis oris does not pull a lip corner inwards: the fit moves it with
    # the guide forces alone, and that is not the anatomy performing FAP 6 negative.
    model, report = head_build()
    (inward,) = [k for k in report.keys if k.fap == 6 and k.sign < 0]
    assert not inward.supported and "guide forces alone" in inward.reason
    assert not any(inward.muscles.values()) and not inward.jaw
    assert model.fap_targets[6] and all(k.reference > 0 for k in model.fap_targets[6])


@pytest.mark.slow
def test_the_report_counts_each_targets_solves_and_steps():
    _, report = head_build()
    for key in report.keys:
        # a fit's rounds, and as many again for a retry at half the reference value
        assert 1 <= key.equilibria <= 2 * FIT_ROUNDS, key
        assert key.newton_steps >= key.equilibria, key
    totals = report.as_dict()
    assert totals["equilibria"] == sum(k.equilibria for k in report.keys)
    assert totals["newton_steps"] == sum(k.newton_steps for k in report.keys)
    _, with_high_level = candide_build()
    assert all(h["equilibria"] >= 1 for h in with_high_level.high_level)
    assert with_high_level.work()[0] == sum(k.equilibria for k in with_high_level.keys) + sum(
        h["equilibria"] for h in with_high_level.high_level
    )


@pytest.mark.slow
def test_played_reference_value_moves_the_point_by_its_reference():
    # without the player's contact pass, which may push a key's lips apart where they meet
    model, report = head_build()
    rig = player.Rig(model, contact=False)
    for key in report.keys:
        if not key.supported:
            continue
        values = np.zeros(68)
        values[key.fap - 1] = key.reference
        positions = rig.positions(values, np.zeros(4, np.int64), np.zeros(6, np.int64))
        part, vertex = model.fdps[fapstream.FAPS[key.fap].feature_point]
        moved = positions[rig.part_slices[part]][vertex] - model.parts[part].vertices[vertex]
        np.testing.assert_allclose(moved, key.achieved, atol=1e-4 * model.fapu.MW0)


@pytest.mark.slow
def test_a_symmetric_head_gives_mirror_image_targets():
    model, _ = head_build()
    skin = model.skin
    mirrored = skin.vertices * np.array([-1.0, 1.0, 1.0])
    from scipy.spatial import cKDTree

    distance, mirror = cKDTree(skin.vertices).query(mirrored)
    assert distance.max() < 1e-3 * model.fapu.MW0, "the head is symmetric vertex for vertex"
    for left, right in PAIRS:
        if left not in model.fap_targets or right not in model.fap_targets:
            continue
        for key_l, key_r in zip(model.fap_targets[left], model.fap_targets[right], strict=True):
            field_l = key_l.displacements[skin.name].dense(len(skin))
            field_r = key_r.displacements[skin.name].dense(len(skin))
            flipped = field_l[mirror] * np.array([-1.0, 1.0, 1.0])
            assert np.abs(flipped - field_r).max() < 0.01 * model.fapu.MW0, (left, right)


@pytest.mark.slow
def test_rigid_parts_and_unsupported_faps_are_recorded():
    model, report = head_build()
    channels = {(c.fap, c.part) for c in model.rigid}
    assert {(23, "eye_l"), (24, "eye_r"), (25, "eye_l"), (27, "eye_l")} <= channels
    assert model.jaw is not None and {"teeth_lower", "tongue"} <= set(model.jaw.parts)
    assert model.head_pivot is not None
    for number in (29, 43, 65, 68):
        assert number in model.unsupported
    assert model.provenance["source_sha256"] == "test"


@pytest.mark.slow
def test_the_model_plays_a_real_stream():
    model, _ = head_build()
    files = corpus_files("fap", "*/*.fap")
    if not files:
        pytest.skip("shared corpus not present")
    for path in files[:4]:
        stream = fapstream.read(path)
        block = player.Animator(model, stream).batch()
        assert np.isfinite(block).all() and block.shape[1] == model.n_vertices


@pytest.mark.slow
@pytest.mark.parametrize("passing", ["a load increment", "none"])
def test_a_high_level_target_is_the_strongest_equilibrium_that_passes(monkeypatch, passing):
    # A stand-in for the fold and bone checks that passes small moves only: the configuration
    # at full strength fails, and so, in the second case, does every equilibrium.
    anatomy = hurried_anatomy()
    synth = Synthesizer(anatomy)
    smile = Configuration(
        "both cheeks up", {"zygomaticus_major_l": 1.0, "zygomaticus_major_r": 1.0}
    )
    synth.solve(smile.muscles, {})
    increments = anatomy.last_increments
    assert len(increments) > 1  # the solve went through lesser strengths (this test's premise)

    def largest(nodes):
        return np.linalg.norm(nodes - anatomy.layers.positions, axis=1).max()

    fraction, nodes = increments[-2]  # the strongest of them
    limit = 1.01 * largest(nodes) if passing != "none" else 0.0
    monkeypatch.setattr(
        synthesis,
        "_checks",
        lambda synth, nodes, jaw: {"inverted_triangles": largest(nodes) > limit},
    )
    _, entry = _high_level_target(synth, _HighLevelTask("expression", 1, smile, 0.0))
    if passing == "none":  # full, half and a quarter strength solved; the weakest is kept
        assert entry["equilibria"] == 3 and entry["strength"] == 0.25
        assert entry["inverted_triangles"]
    else:  # no second solve
        assert entry["equilibria"] == 1 and entry["strength"] == fraction
        assert not entry["inverted_triangles"] and entry["converged"]
        assert entry["muscles"] == {m: c * fraction for m, c in smile.muscles.items()}


@pytest.mark.slow
def test_visemes_and_expressions_come_from_the_solver():
    model, report = candide_build()
    assert set(model.visemes) == set(range(1, 15)) and set(model.expressions) == set(range(1, 7))
    jaw_open = [t for t in report.high_level if t["kind"] == "viseme" and t["name"] == "aa"][0]
    assert jaw_open["jaw_open"] > 0.1
    aa = model.visemes[10].displacements["skin"].dense(len(model.skin))
    chin = model.fdps["2.1"][1]
    assert aa[chin, 1] < -0.02 * model.fapu.MW0  # aa opens the jaw


def write_head(tmp_path, vertices=600, drop=()):
    from afm.head import generate_head

    head = generate_head(vertices=vertices)
    parts = [
        afm.Part(n, p.vertices, p.triangles, role=n, colors=p.colors) for n, p in head.parts.items()
    ]
    afm.write_mesh(parts, tmp_path / "head.obj")
    afm.write_fdp({k: v for k, v in head.fdps.items() if k not in drop}, tmp_path / "head.fdp")
    return tmp_path / "head.obj", tmp_path / "head.fdp"


@pytest.mark.slow
def test_afm_build_command_writes_model_and_report(tmp_path):
    mesh, fdp = write_head(tmp_path)
    result = CliRunner().invoke(
        main,
        [
            "build",
            str(mesh),
            str(fdp),
            "-o",
            str(tmp_path / "face.afm"),
            "--fap",
            "3",
            "--report",
            str(tmp_path / "b.json"),
            "--jobs",
            "2",
            "--quiet",
        ],
    )
    assert result.exit_code == 0, result.output
    assert "TAFM" in result.output and "(2 workers)" in result.output
    model = afm.load(tmp_path / "face.afm")
    assert 3 in model.fap_targets and len(model.visemes) == 14
    report = json.loads((tmp_path / "b.json").read_text())
    assert report["tb_seconds"] > 0 and report["keys"][0]["fap"] == 3
    assert "reference" in report["keys"][0] and "angle" in report["keys"][0]


@pytest.mark.slow
def test_afm_build_names_missing_points_and_muscles(tmp_path):
    mesh, fdp = write_head(tmp_path, drop=("5.3",))
    result = CliRunner().invoke(main, ["build", str(mesh), str(fdp), "-o", str(tmp_path / "f.afm")])
    assert result.exit_code == 1
    assert "zygomaticus_major_l needs 5.3" in result.output and "Traceback" not in result.output
    assert not (tmp_path / "f.afm").exists()
    result = CliRunner().invoke(
        main,
        [
            "build",
            str(mesh),
            str(fdp),
            "-o",
            str(tmp_path / "f.afm"),
            "--allow-missing",
            "--fap",
            "31",
            "--low-level-only",
            "--quiet",
        ],
    )
    assert result.exit_code == 0, result.output
    assert "left out zygomaticus_major_l" in result.output


def test_afm_build_bad_options(tmp_path):
    mesh, fdp = write_head(tmp_path)
    result = CliRunner().invoke(main, ["build", str(mesh), str(fdp), "-o", str(tmp_path / "x.obj")])
    assert result.exit_code == 2 and ".afm" in result.output
    result = CliRunner().invoke(
        main, ["build", str(tmp_path / "nope.obj"), str(fdp), "-o", str(tmp_path / "x.afm")]
    )
    assert result.exit_code == 1 and "nope.obj" in result.output
    result = CliRunner().invoke(
        main, ["build", str(mesh), str(fdp), "-o", str(tmp_path / "x.afm"), "--jobs", "0"]
    )
    assert result.exit_code == 2 and "--jobs" in result.output


def test_load_inputs_reads_the_sample_files():
    inputs = load_inputs("samples/head.obj", "samples/head.fdp")
    assert inputs.skin.name == "skin" and {"eye_l", "eye_r", "teeth_lower", "tongue"} <= {
        p.role for p in inputs.parts.values()
    }
    assert 45 < inputs.fapu.MW0 < 55


def test_skin_problems_are_reported_where_they_are():
    skin, _, vertex_of = candide_inputs(levels=0)
    problems = skin_problems(skin, vertex_of)
    (note,) = problems.notes
    assert "pairs of triangles intersect" in note and "near FDP" in note
    assert 0 < len(problems.triangles) < len(skin.triangles) / 5
    flat = afm.Part("skin", skin.vertices, np.vstack([skin.triangles, [[0, 0, 1]]]), role="skin")
    problems = skin_problems(flat, vertex_of)
    assert any(
        f"triangle {len(skin.triangles)} near FDP" in n and "degenerate" in n
        for n in problems.notes
    )
    assert len(skin.triangles) in problems.triangles


def test_afm_build_refuses_a_tangled_skin(tmp_path):
    from afm.head import generate_head

    head = generate_head(vertices=600)
    skin = head.parts["skin"]
    crumpled = skin.vertices + np.random.default_rng(1).normal(0, 8.0, skin.vertices.shape)
    afm.write_mesh([afm.Part("skin", crumpled, skin.triangles)], tmp_path / "tangle.obj")
    afm.write_fdp({k: v for k, v in head.fdps.items() if v[0] == "skin"}, tmp_path / "tangle.fdp")
    out = tmp_path / "tangle.afm"
    result = CliRunner().invoke(
        main, ["build", str(tmp_path / "tangle.obj"), str(tmp_path / "tangle.fdp"), "-o", str(out)]
    )
    assert result.exit_code == 1, result.output
    assert "tangle.obj" in result.output and "too broken to simulate" in result.output
    assert not out.exists()


@pytest.mark.slow
def test_the_upper_eyelid_closes_for_a_blink():
    model, report = head_build()
    # the first key up the range is the one at the FAP's reference value
    key = [k for k in report.keys if k.fap == 19 and k.sign > 0][0]
    assert key.supported, key.reason
    assert key.reference >= 0.5 * key.requested_reference  # at least half of 700 IRISD units
    assert any(k.reference > 0 for k in model.fap_targets[19])
