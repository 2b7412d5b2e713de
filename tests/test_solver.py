"""The equilibrium solver's derivatives, checked against finite differences, and its convergence
on a strongly compressed lattice."""

from types import SimpleNamespace

import numpy as np
import pytest
from anatomies import head_inputs

from afm.builder import build_anatomy
from afm.builder.lips import LipContact
from afm.builder.muscles import LinearMuscle, MuscleLoad, SphincterMuscle
from afm.builder.params import LayerParams
from afm.builder.solver import DynamicSystem, pair_forces, spring_forces

LAYER = LayerParams()


def numeric_jacobian(force, x: np.ndarray, step: float = 1e-6) -> np.ndarray:
    """-d force / d x by central differences, for a force on all of x (flattened)."""
    columns = []
    for i in range(x.size):
        dx = np.zeros(x.size)
        dx[i] = step
        plus = force((x.ravel() + dx).reshape(x.shape)).ravel()
        minus = force((x.ravel() - dx).reshape(x.shape)).ravel()
        columns.append(-(plus - minus) / (2 * step))
    return np.array(columns).T


@pytest.mark.parametrize("strain", [-0.3, 0.05, 0.4])  # compressed, linear, past the threshold
def test_spring_block_is_the_derivative_of_its_force(strain):
    pairs = np.array([[0, 1]])
    rest = np.array([2.0])
    stiffness = np.array([3.0])
    x = np.array([[0.0, 0.0, 0.0], [2.0 * (1 + strain), 0.0, 0.0]]) @ _tilt()

    def force(y):
        return spring_forces(y, pairs, rest, stiffness, LAYER, False)[0]

    _, energy, blocks = spring_forces(x, pairs, rest, stiffness, LAYER, True)
    exact = blocks.exact[0]
    expected = numeric_jacobian(force, x)
    np.testing.assert_allclose(expected[:3, :3], exact, atol=1e-6)
    np.testing.assert_allclose(expected[:3, 3:], -exact, atol=1e-6)
    # the definite block drops only a compressed spring's negative sideways stiffness
    eigenvalues = np.linalg.eigvalsh(blocks.definite[0])
    assert eigenvalues.min() > -1e-12
    if strain > 0:
        np.testing.assert_allclose(blocks.definite[0], exact)
    else:
        assert np.linalg.eigvalsh(exact).min() < 0
    # and the forces are the energy's downhill gradient
    gradient = numeric_jacobian(
        lambda y: np.full(1, spring_forces(y, pairs, rest, stiffness, LAYER, False)[1]), x
    )
    np.testing.assert_allclose(-gradient.ravel(), -force(x).ravel(), atol=1e-6)
    assert energy > 0


def test_assembled_matrix_is_the_derivative_of_the_forces():
    # Three springs (one stretched past the strain threshold, two compressed) and a tetrahedron
    # over five nodes, one node outside the dynamic set: the matrix that the kernels assemble at
    # their slots is -d force / d x of the four others. (The tetrahedron's blocks are
    # Gauss-Newton ones, exact where its volume is at rest.)
    rng = np.random.default_rng(7)
    x = rng.normal(size=(5, 3))
    pairs = np.array([[0, 1], [1, 2], [3, 4]])
    rest = np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1) * np.array([0.7, 1.1, 1.3])
    stiffness = np.array([2.0, 3.0, 1.5])
    nodes = np.array([[0, 1, 2, 3]])
    e = x[nodes[0, 1:]] - x[nodes[0, 0]]
    volume = np.array([np.dot(e[0], np.cross(e[1], e[2])) / 6.0])
    springs = SimpleNamespace(pairs=pairs, rest=rest, stiffness=stiffness)
    tets = SimpleNamespace(nodes=nodes, rest=volume, modulus=np.array([4.0]))
    dynamic = np.array([0, 1, 2, 3])
    system = DynamicSystem(dynamic, 5, pairs, nodes, np.ones(5))
    elements = system.elements(springs, tets)

    def force(y):
        return elements.terms(y, LAYER, False)[0][dynamic]

    def moved(y_dynamic):
        y = x.copy()
        y[dynamic] = y_dynamic
        return force(y)

    stiffness_data = elements.terms(x, LAYER, True)[2]
    matrix = system.matrix(stiffness_data.exact, mass=0.0).toarray()
    np.testing.assert_allclose(matrix, numeric_jacobian(moved, x[dynamic]), atol=1e-6)
    definite = system.matrix(stiffness_data.definite, mass=0.0).toarray()
    # the compressed springs' negative sideways stiffness: in the exact matrix, not the definite
    assert np.linalg.eigvalsh(definite).min() > -1e-9
    assert np.linalg.eigvalsh(matrix).min() < -1e-9


def _tilt() -> np.ndarray:
    """A rotation, so that the spring lies along no axis."""
    a, b = 0.4, 0.7
    rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, np.cos(b), -np.sin(b)], [0, np.sin(b), np.cos(b)]])
    return rz @ rx


def muscles():
    rng = np.random.default_rng(3)
    linear = LinearMuscle(
        "linear", 0, 1, np.array([5.0, 1.0, -2.0]), np.zeros(3), 1.0, np.arange(4), rng.random(4)
    )
    sphincter = SphincterMuscle(
        "sphincter", np.array([0.2, -0.1, 0.5]), 3.0, 1.5, np.arange(4), rng.random(4)
    )
    return linear, sphincter


@pytest.mark.parametrize("which", [0, 1])
@pytest.mark.parametrize("near", [False, True])  # the sphincter's core, where its pull fades
def test_muscle_stiffness_and_energy_are_the_derivatives_of_its_pull(which, near):
    muscle = muscles()[which]
    rng = np.random.default_rng(5)
    x = rng.normal(size=(4, 3)) * (0.2 if near else 2.0)
    if near:
        x[:, :2] += muscle.epicentre[:2] if which else 0.0
    load = MuscleLoad([(muscle, 0.7)])
    nodes, blocks = load.stiffness(x)
    jacobian = numeric_jacobian(load.forces, x)
    for node, block in zip(nodes, blocks, strict=True):
        rows = slice(3 * node, 3 * node + 3)
        np.testing.assert_allclose(jacobian[rows, rows], block, atol=1e-6)
    gradient = numeric_jacobian(lambda y: np.full(1, load.energy(y)), x)
    np.testing.assert_allclose(-gradient.ravel(), -load.forces(x).ravel(), atol=1e-6)


def test_a_strongly_compressed_lattice_reaches_equilibrium():
    # Half the zygomaticus on a 500-vertex head bunches the cheek: with the compressed springs'
    # negative stiffness left out of the steps, this crept for 180 steps and did not converge.
    parts, points, _ = head_inputs(500)
    anatomy = build_anatomy(parts["skin"], points, eyes=[parts["eye_l"], parts["eye_r"]])
    anatomy.solve({"zygomaticus_major_l": 0.5})
    stats = anatomy.last_stats
    assert stats.converged and stats.steps < 60
    assert stats.residual < anatomy.params.solver.force_tolerance * anatomy.force_scale


def test_lip_contact_pushes_only_where_the_lips_overlap():
    contact = LipContact(
        np.array([[0, 1], [2, 3]]), np.array([5.0, 5.0]), np.array([0.0, 1.0, 0.0])
    )
    every = np.arange(2)
    # pair (0, 1): the upper node 0.3 below the lower one; pair (2, 3): apart
    x = np.array([[0.1, -0.3, 0.2], [0.0, 0.0, 0.0], [1.0, 0.5, 0.0], [1.0, 0.0, 0.1]])
    push, energy, blocks = contact.terms(x, every, True)
    forces = pair_forces(contact.pairs, push, len(x))
    assert energy == pytest.approx(0.5 * 5.0 * 0.3**2)
    np.testing.assert_allclose(forces[0], [0.0, 1.5, 0.0])  # pushed up
    np.testing.assert_allclose(forces[1], [0.0, -1.5, 0.0])  # pushed down
    assert not forces[2:].any() and not blocks[1].any()

    def force(y):
        return pair_forces(contact.pairs, contact.terms(y, every, False)[0], len(y))

    jacobian = numeric_jacobian(force, x)
    np.testing.assert_allclose(jacobian[:3, :3], blocks[0], atol=1e-6)
    np.testing.assert_allclose(jacobian[:3, 3:6], -blocks[0], atol=1e-6)


def test_lips_pressed_together_meet_and_do_not_pass():
    parts, points, vertex_of = head_inputs(900)
    anatomy = build_anatomy(parts["skin"], points, eyes=[parts["eye_l"], parts["eye_r"]])
    assert anatomy.lip_contact is not None
    moved = anatomy.solve({"orbicularis_oris": 0.6})
    assert anatomy.last_stats.converged
    x = anatomy.last_nodes
    pairs = anatomy.lip_contact.pairs
    gaps = (x[pairs[:, 0]] - x[pairs[:, 1]]) @ anatomy.lip_contact.up
    # they meet (the mouth is shut), and overlap by no more than a small fraction of MW0
    gap = moved[vertex_of["2.2"], 1] - moved[vertex_of["2.3"], 1]
    assert gap < 0.1 * (points["2.2"][1] - points["2.3"][1])
    assert gaps.min() > -0.01 * anatomy.fapu.MW0


def hinge_energy_and_forces(x, nodes, rest, weight):
    from afm.builder.assembly import hinge_terms

    forces = np.zeros_like(x)
    none = np.zeros((0, 9))
    energy = hinge_terms(
        x, nodes, rest, weight, np.full((len(nodes), 16), -1, np.int64), forces, none, none
    )
    return energy, forces


def test_the_skins_bending_forces_are_the_gradient_of_its_energy():
    # two triangles folded about their shared edge (0, 1), bent from their rest angle
    x = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.4, 0.9, 0.1], [0.6, -0.8, 0.5]])
    nodes = np.array([[0, 1, 2, 3]])
    rest, weight = np.array([0.3]), np.array([2.0])
    energy, forces = hinge_energy_and_forces(x, nodes, rest, weight)
    assert energy > 0
    step = 1e-6
    for node in range(4):
        for axis in range(3):
            moved = x.copy()
            moved[node, axis] += step
            ahead = hinge_energy_and_forces(moved, nodes, rest, weight)[0]
            moved[node, axis] -= 2 * step
            behind = hinge_energy_and_forces(moved, nodes, rest, weight)[0]
            assert forces[node, axis] == pytest.approx(-(ahead - behind) / (2 * step), abs=1e-5)
    # a rigid motion changes nothing: the forces sum to zero
    np.testing.assert_allclose(forces.sum(axis=0), 0.0, atol=1e-9)


def test_the_lid_tether_pulls_back_only_what_left_the_eye():
    from afm.builder.skull import EyeTether

    centre = np.array([0.0, 0.0, 0.0])
    tether = EyeTether(np.array([0, 1]), np.tile(centre, (2, 1)), np.array([1.0, 1.0]), 5.0)
    x = np.array([[0.0, 1.2, 0.3], [0.0, 0.0, 0.9]])  # node 0 off the eye, node 1 on its inside

    def force(y):
        out = np.zeros_like(y)
        nodes, pulls = tether.forces(y, 1.0)
        out[nodes] = pulls
        return out

    f = force(x)
    assert not f[1].any() and f[0] @ x[0] < 0  # inwards, on the node that left
    distance = np.linalg.norm(x[0])
    assert tether.energy(x, 1.0) == pytest.approx(0.5 * 5.0 * (distance - 1.0) ** 2)
    nodes, blocks = tether.stiffness(x, 1.0)
    np.testing.assert_array_equal(nodes, [0])
    np.testing.assert_allclose(numeric_jacobian(force, x)[:3, :3], blocks[0], atol=1e-5)
