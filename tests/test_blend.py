"""Blending against a direct numpy reference, rigid motion, and the Animator API."""

import numpy as np
import pytest
from afmmodels import random_model

import afm
import fapstream
from player import Animator, Rig, head_rotation, rotation_matrices


def reference_curve(value: float, refs: list[float], deltas: list[np.ndarray]) -> np.ndarray:
    """Piecewise-linear through (0, 0) and (ref_i, D_i), held at the outermost key past it and
    zero on a side without keys; written plainly."""
    side = [(r, d) for r, d in zip(refs, deltas, strict=True) if r * value > 0]
    if not side:
        return np.zeros_like(deltas[0])
    side.sort(key=lambda rd: abs(rd[0]))
    nodes = [0.0] + [abs(r) for r, _ in side]
    moves = [np.zeros_like(deltas[0])] + [d for _, d in side]
    x = min(abs(value), nodes[-1])
    for k in range(len(nodes) - 1):
        if x <= nodes[k + 1]:
            t = (x - nodes[k]) / (nodes[k + 1] - nodes[k])
            return moves[k] + t * (moves[k + 1] - moves[k])
    raise AssertionError


def reference_effective_values(rig: Rig, values: np.ndarray) -> np.ndarray:
    """`player.decouple`'s bounded least squares, solved by scipy instead of the active set."""
    from scipy.optimize import lsq_linear

    c = rig.coupling
    v = values[c.columns]
    out = values.copy()
    if np.count_nonzero(v) < 2:
        return out
    table = np.where(v[None, :] >= 0, c.positive, c.negative)
    first = np.where(v >= 0, c.first[:, 1], c.first[:, 0])
    last_up, last_down = c.last[:, 1], c.last[:, 0]
    alpha = np.where(first > 0, np.minimum(np.abs(v) / (0.1 * np.maximum(first, 1e-300)), 1), 0)
    follow = 0.1 + 100.0 * (1 - alpha)
    low = np.maximum(np.minimum(0, 1.5 * v), -last_down)
    high = np.minimum(np.maximum(0, 1.5 * v), last_up)
    fixed = low >= high
    a = np.vstack([np.sqrt(alpha)[:, None] * table, np.diag(np.sqrt(follow))])
    b = np.concatenate([np.sqrt(alpha) * v, np.sqrt(follow) * v])
    u = np.where(fixed, low, 0.0)
    free = ~fixed
    if free.any():
        rhs = b - a[:, fixed] @ u[fixed]
        u[free] = lsq_linear(a[:, free], rhs, bounds=(low[free], high[free]), tol=1e-12).x
    out[c.columns] = u
    return out


def rodrigues(axis, angle):
    axis = np.asarray(axis, float)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def reference_positions(rig: Rig, values, viseme, expression) -> dict:
    """The composition rule, part by part, with loops and dense arrays: the keys at the frame's
    effective values, the visemes and expressions faded where low-level FAPs drive their region,
    the rigid channels, the head."""
    model = rig.model
    out = {name: part.vertices.astype(np.float64).copy() for name, part in model.parts.items()}
    effective = reference_effective_values(rig, np.asarray(values, np.float64))
    for number, keys in model.fap_targets.items():
        for name, part in model.parts.items():
            dense = []
            for key in keys:
                d = np.zeros((len(part), 3))
                if name in key.displacements:
                    disp = key.displacements[name]
                    d[disp.indices] = disp.deltas
                dense.append(d)
            out[name] += reference_curve(
                float(effective[number - 1]), [k.reference for k in keys], dense
            )
    weights = {}
    for select, w in ((viseme[0], viseme[2] / 63), (viseme[1], 1 - viseme[2] / 63)):
        if select:
            weights[("v", select)] = weights.get(("v", select), 0) + w
    for select, intensity in ((expression[0], expression[1]), (expression[2], expression[3])):
        if select:
            weights[("e", select)] = weights.get(("e", select), 0) + intensity / 63
    regions = rig.regions
    activity = np.zeros(len(regions.masks))
    for column in range(68):
        region, value = regions.fap_region[column], values[column]
        scale = regions.scale[column, 1 if value > 0 else 0]
        if region >= 0 and value != 0 and scale > 0:
            activity[region] = max(activity[region], min(abs(value) / scale, 1.0))
    keep = (regions.masks * (1 - activity)[:, None]).sum(axis=0)
    for (kind, number), w in weights.items():
        target = (model.visemes if kind == "v" else model.expressions).get(number)
        if target is None:
            continue
        for name, disp in target.displacements.items():
            kept = keep[rig.part_slices[name]][disp.indices, None]
            out[name][disp.indices] += w * kept * disp.deltas
    for channel in model.rigid:
        amount = values[channel.fap - 1] * channel.per_unit
        p = out[channel.part]
        if channel.kind == "rotate":
            out[channel.part] = (p - channel.pivot) @ rodrigues(
                channel.axis, amount
            ).T + channel.pivot
        else:
            out[channel.part] = p + amount * np.asarray(channel.axis)
    pitch, yaw, roll = (values[k] * 1e-5 for k in (47, 48, 49))
    r = rodrigues([0, 1, 0], yaw) @ rodrigues([1, 0, 0], pitch) @ rodrigues([0, 0, 1], roll)
    for name in out:
        out[name] = (out[name] - model.head_pivot) @ r.T + model.head_pivot
    return out


def random_frames(model, rng, n):
    values = np.zeros((n, 68))
    for number in model.fap_targets:
        values[:, number - 1] = rng.uniform(-3000, 3000, n)
    values[:, 22] = rng.uniform(-50000, 50000, n)
    values[:, 24] = rng.uniform(-50000, 50000, n)
    values[:, 26] = rng.uniform(-300, 300, n)
    values[:, 47:50] = rng.uniform(-40000, 40000, (n, 3))
    viseme = np.stack(
        [rng.integers(0, 15, n), rng.integers(0, 15, n), rng.integers(0, 64, n), np.zeros(n)], 1
    )
    expression = np.stack(
        [
            rng.integers(0, 7, n),
            rng.integers(0, 64, n),
            rng.integers(0, 7, n),
            rng.integers(0, 64, n),
        ]
        + [np.zeros(n)] * 2,
        1,
    )
    # the first frames barely drive their low-level FAPs, so the visemes and expressions play
    values[: n // 2, :47] *= rng.uniform(0, 0.05, (n // 2, 1))
    return values, viseme.astype(np.int64), expression.astype(np.int64)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(5))
def test_blending_matches_the_reference(seed):
    model = random_model(seed)
    rig = Rig(model, contact=False)
    rng = np.random.default_rng(100 + seed)
    values, viseme, expression = random_frames(model, rng, 6)
    batch = rig.batch(values, viseme, expression)
    for f in range(len(values)):
        expected = reference_positions(rig, values[f], viseme[f], expression[f])
        single = rig.positions(values[f], viseme[f], expression[f])
        for name, rows in rig.part_slices.items():
            scale = max(1.0, np.abs(expected[name]).max())
            np.testing.assert_allclose(single[rows], expected[name], atol=2e-5 * scale)
            np.testing.assert_allclose(batch[f, rows], single[rows], atol=2e-5 * scale)


@pytest.mark.slow
def test_one_rig_serves_several_threads():
    # Each thread has its own scratch block: frames computed at once come out as one at a time.
    from concurrent.futures import ThreadPoolExecutor

    rig = Rig(random_model(3))
    values, viseme, expression = random_frames(rig.model, np.random.default_rng(7), 40)
    alone = [rig.positions(values[f], viseme[f], expression[f]) for f in range(40)]

    def frame(f):
        return rig.positions(values[f], viseme[f], expression[f])

    with ThreadPoolExecutor(4) as pool:
        together = list(pool.map(frame, list(range(40)) * 5))
    for f, got in enumerate(together):
        np.testing.assert_array_equal(got, alone[f % 40])


def test_zero_faps_give_the_neutral_face_exactly():
    model = random_model(1)
    rig = Rig(model)
    frame = rig.positions(np.zeros(68), np.zeros(4, np.int64), np.zeros(6, np.int64))
    for name, rows in rig.part_slices.items():
        assert np.array_equal(frame[rows], model.parts[name].vertices)


def single_key_model(reference: float) -> afm.AnimatableFaceModel:
    base = random_model(2)
    key = afm.MorphKey({"skin": afm.Displacement([4], [[1.0, 2.0, 3.0]])}, reference=reference)
    return afm.AnimatableFaceModel(
        list(base.parts.values()), base.fdps, base.fapu, fap_targets={3: [key]}
    )


@pytest.mark.parametrize("reference", [1024.0, -600.0])
def test_one_key_is_value_over_reference_up_to_it_then_holds(reference):
    # Streams drive FAPs far past a model's keys: past its outermost key a target holds (more
    # would tear the face), and it never plays backwards for a value of the other sign.
    rig = Rig(single_key_model(reference), contact=False)
    for value, weight in ((-2 * reference, 0.0), (0.25 * reference, 0.25), (3 * reference, 1.0)):
        values = np.zeros(68)
        values[2] = value
        weights = rig.weights(values[None], np.zeros((1, 4)), np.zeros((1, 6)))
        assert weights[0, 0] == pytest.approx(weight)
        moved = rig.positions(values, np.zeros(4, np.int64), np.zeros(6, np.int64))
        np.testing.assert_allclose(
            moved[4] - rig.neutral[4], np.array([1.0, 2.0, 3.0]) * weight, rtol=1e-5
        )


def test_rigid_rotation_keeps_lengths_and_pivot():
    model = random_model(3)
    rig = Rig(model)
    values = np.zeros(68)
    values[22] = 70000  # yaw_l_eyeball, 0.7 rad
    eye = rig.part_slices["eye_l"]
    moved = rig.positions(values, np.zeros(4, np.int64), np.zeros(6, np.int64))[eye]
    neutral = model.parts["eye_l"].vertices
    pivot = np.array([30.0, 40.0, 50.0])
    np.testing.assert_allclose(
        np.linalg.norm(moved - pivot, axis=1), np.linalg.norm(neutral - pivot, axis=1), rtol=1e-5
    )
    assert not np.allclose(moved, neutral)
    r = rotation_matrices(np.array([0.0, 1.0, 0.0]), np.array([0.7]))[0]
    assert np.allclose(r @ r.T, np.eye(3)) and np.isclose(np.linalg.det(r), 1)


def test_head_rotation_signs_follow_the_standard():
    # +yaw turns the gaze (+z) to the face's left (+x); +pitch looks down; +roll tips to the right.
    gaze = np.array([0.0, 0.0, 1.0])
    up = np.array([0.0, 1.0, 0.0])
    assert (head_rotation(np.array([0.0]), np.array([0.2]), np.array([0.0]))[0] @ gaze)[0] > 0
    assert (head_rotation(np.array([0.2]), np.array([0.0]), np.array([0.0]))[0] @ gaze)[1] < 0
    assert (head_rotation(np.array([0.0]), np.array([0.0]), np.array([0.2]))[0] @ up)[0] < 0


def test_head_rotation_keeps_the_pivot_and_lengths():
    model = random_model(4)
    rig = Rig(model)
    values = np.zeros(68)
    values[47:50] = [20000, -30000, 10000]
    moved = rig.positions(values, np.zeros(4, np.int64), np.zeros(6, np.int64))
    pivot = model.head_pivot
    np.testing.assert_allclose(
        np.linalg.norm(moved - pivot, axis=1),
        np.linalg.norm(rig.neutral - pivot, axis=1),
        rtol=1e-5,
    )


def stream_for(model, n=10, fps=25.0):
    rng = np.random.default_rng(7)
    values, viseme, expression = random_frames(model, rng, n)
    viseme[:, 0] = 3
    viseme[:, 1] = 0
    return fapstream.FapStream.from_frames(
        np.round(values).astype(np.int32), fps=fps, viseme=viseme, expression=expression
    )


def test_animator_at_the_stream_rate_gives_the_stream_frames():
    model = random_model(5)
    stream = stream_for(model)
    animator = Animator(model, stream)
    assert len(animator) == len(stream)
    rig = animator.rig
    held = stream.held()
    batch = animator.batch()
    poses = list(animator.frames(chunk=3))
    assert [p.index for p in poses] == list(range(len(stream)))
    for f, pose in enumerate(poses):
        expected = rig.positions(held.values[f].astype(float), held.viseme[f], held.expression[f])
        np.testing.assert_allclose(pose.stacked, expected, atol=1e-3)
        np.testing.assert_allclose(batch[f], expected, atol=1e-3)
        assert set(pose.positions) == set(model.parts)
        assert pose.time == pytest.approx(f / 25)
    np.testing.assert_allclose(animator.pose_at(0.2).stacked, batch[5], atol=1e-3)


def test_animator_at_another_rate_interpolates_low_level_faps():
    model = random_model(6)
    values = np.zeros((3, 68), np.int32)
    number = next(iter(model.fap_targets))
    values[:, number - 1] = [0, 1000, 0]
    stream = fapstream.FapStream.from_frames(values, fps=10)
    animator = Animator(model, stream, fps=20)
    assert len(animator) == 6  # 0.3 s at 20 fps
    low, _, _ = animator.values_at(animator.times())
    assert low[:, number - 1].tolist() == pytest.approx([0, 500, 1000, 500, 0, 0])


def test_selects_hold_and_blend_interpolates_while_they_stay():
    model = random_model(7)
    values = np.zeros((3, 68), np.int32)
    viseme = np.array([[3, 0, 63, 0], [3, 0, 0, 0], [5, 0, 63, 0]])
    stream = fapstream.FapStream.from_frames(values, fps=10, viseme=viseme)
    _, vis, _ = Animator(model, stream, fps=20).values_at(np.array([0.05, 0.15]))
    assert vis[0].tolist() == pytest.approx([3, 0, 31.5, 0])  # same selects: blend interpolated
    assert vis[1].tolist() == pytest.approx([3, 0, 0, 0])  # select changes at 0.2: held


def test_live_mode_follows_pushed_frames_and_holds():
    model = random_model(8)
    live = Animator.live(model)
    number = next(iter(model.fap_targets))
    first = live.push({number: 700})
    held = live.push({})
    assert np.array_equal(first.stacked, held.stacked)
    values = np.zeros(68)
    values[number - 1] = 700
    expected = Rig(model).positions(values, np.zeros(4, np.int64), np.zeros(6, np.int64))
    np.testing.assert_allclose(first.stacked, expected, atol=1e-5)
    text = fapstream.format_stream(stream_for(model, n=3))
    for frame in fapstream.iter_frames(text=text):
        pose = live.push(frame)
    assert pose.index == 4
    with pytest.raises(KeyError):
        live.push({"no_such_fap": 1})


def test_one_frame_takes_any_integer_records_and_checks_shapes():
    model = random_model(3)
    rig = Rig(model)
    values, viseme, expression = random_frames(model, np.random.default_rng(7), 1)
    expected = rig.positions(values[0], viseme[0], expression[0])
    narrow = rig.positions(values[0], viseme[0].astype(np.int32), expression[0].astype(np.int32))
    np.testing.assert_array_equal(narrow, expected)
    with pytest.raises(ValueError, match=r"\(N, 68\)"):
        rig.positions(values[0, :60], viseme[0], expression[0])
    with pytest.raises(ValueError, match=r"\(N, 68\)"):
        rig.batch(values, viseme[:, :3], expression)


def test_one_frame_from_a_strided_view():
    model = random_model(4)
    rig = Rig(model)
    values, viseme, expression = random_frames(model, np.random.default_rng(8), 3)
    columns = np.asfortranarray(values)  # rows of a Fortran array are strided views
    np.testing.assert_array_equal(
        rig.positions(columns[1], viseme[1], expression[1]),
        rig.positions(values[1], viseme[1], expression[1]),
    )
