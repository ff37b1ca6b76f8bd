"""Inverse kinematics and pose against SPEC §6 and the numpy reference."""

from __future__ import annotations

import numpy as np
import pmech
import pytest
from reference import HOME, random_poses, reference_chords, reference_lengths, reference_position, rotation, square

# SPEC §6: X = [z, alpha, beta] -> d_1 .. d_4, to 12 decimals.
SPEC_VECTORS = [
    ([0.7, 0.0, 0.0], [0.713667289428, 0.713667289428, 0.713667289428, 0.713667289428]),
    ([0.7, 0.3, -0.2], [0.805530316297, 0.810930417277, 0.689674409190, 0.678391435265]),
    ([0.72, np.pi / 6, 0.0], [0.946025809782, 0.842924077245, 0.749940716137, 0.842924077245]),
    ([0.7, 0.0, np.pi / 6], [0.713667289428, 0.538690964512, 0.713667289428, 0.874521557909]),
]


@pytest.mark.parametrize(("x", "lengths"), SPEC_VECTORS)
def test_spec_vectors(params, x, lengths):
    d = pmech.ik(params, np.array(x))
    assert d.shape == (4,)
    assert d.dtype == np.float64
    np.testing.assert_allclose(d, lengths, rtol=0, atol=1e-9)
    np.testing.assert_allclose(pmech.inverse_kinematics(params, np.array(x)).lengths, lengths, rtol=0, atol=1e-9)


def test_spec_vectors_vectorised(params):
    x = np.array([v[0] for v in SPEC_VECTORS])
    d = pmech.ik(params, x)
    assert d.shape == (4, 4)
    np.testing.assert_allclose(d, [v[1] for v in SPEC_VECTORS], rtol=0, atol=1e-9)


def test_limb_geometry_matches_reference(params):
    rng = np.random.default_rng(1)
    for x in random_poses(rng, 50):
        g = pmech.inverse_kinematics(params, x)
        chords = reference_chords(x)
        lengths = np.linalg.norm(chords, axis=1)
        r = rotation(x[1], x[2])
        np.testing.assert_allclose(g.lengths, lengths, rtol=0, atol=1e-13)
        np.testing.assert_allclose(g.directions, chords / lengths[:, None], rtol=0, atol=1e-13)
        np.testing.assert_allclose(g.base_points, square(0.2), rtol=0, atol=0)
        np.testing.assert_allclose(g.platform_offsets, square(0.339) @ r.T, rtol=0, atol=1e-15)
        np.testing.assert_allclose(g.pose.rotation, r, rtol=0, atol=1e-15)
        np.testing.assert_allclose(g.pose.position, reference_position(x), rtol=0, atol=1e-15)
        np.testing.assert_array_equal(g.pose.task, x)
        assert g.lengths.shape == (4,)
        assert g.directions.shape == g.base_points.shape == g.platform_offsets.shape == (4, 3)


def test_limb_planes(params):
    """SPEC §2: limbs 1, 3 stay in x = 0; limbs 2, 4 stay perpendicular to v."""
    rng = np.random.default_rng(2)
    g = pmech.inverse_kinematics(params, random_poses(rng, 200))
    np.testing.assert_allclose(g.directions[:, [0, 2], 0], 0.0, atol=1e-15)
    v_axis = g.pose.rotation[:, :, 1]
    for limb in (1, 3):
        np.testing.assert_allclose(np.einsum("ni,ni->n", g.directions[:, limb], v_axis), 0.0, atol=1e-14)


def test_pose_is_rot_x_rot_y(params):
    rng = np.random.default_rng(3)
    x = random_poses(rng, 20)
    p = pmech.pose(x)
    assert p.rotation.shape == (20, 3, 3)
    for k in range(20):
        np.testing.assert_allclose(p.rotation[k], rotation(x[k, 1], x[k, 2]), atol=1e-15)
        np.testing.assert_allclose(p.position[k], reference_position(x[k]), atol=1e-15)
    np.testing.assert_array_equal(p.task, x)


def test_task_from_rotation_height_inverts_pose():
    rng = np.random.default_rng(4)
    x = np.column_stack([rng.uniform(0.6, 0.8, 100), rng.uniform(-1.5, 1.5, 100), rng.uniform(-3.0, 3.0, 100)])
    rotations = np.array([rotation(a, b) for _, a, b in x])
    back = pmech.task_from_rotation_height(rotations, x[:, 0].copy(), 1e-12)
    np.testing.assert_allclose(back, x, atol=1e-14)
    one = pmech.task_from_rotation_height(rotations[0], float(x[0, 0]), 1e-12)
    assert one.shape == (3,)
    np.testing.assert_array_equal(one, back[0])


def test_ik_is_inverse_kinematics_lengths(params):
    x = random_poses(np.random.default_rng(5), 30)
    np.testing.assert_array_equal(pmech.ik(params, x), pmech.inverse_kinematics(params, x).lengths)


def test_check_stroke(params):
    pmech.check_stroke(params, pmech.ik(params, HOME))
    pmech.check_stroke(params, np.full((3, 4), 0.7))
    pmech.check_stroke(params, np.array([params.stroke_min, params.stroke_max, 0.7, 0.7]))
    with pytest.raises(pmech.KinematicsError, match="limb 3 length 0.3 m is outside the stroke") as e:
        pmech.check_stroke(params, np.array([0.7, 0.7, 0.3, 0.7]))
    assert e.value.row is None
    lengths = np.full((5, 4), 0.7)
    lengths[3, 1] = 2.0
    with pytest.raises(pmech.KinematicsError, match="^row 3: limb 2 length 2 m") as e:
        pmech.check_stroke(params, lengths)
    assert e.value.row == 3


def test_reference_lengths_helper_agrees_with_spec():
    # Guards the reference itself against a silent error.
    for x, lengths in SPEC_VECTORS:
        np.testing.assert_allclose(reference_lengths(np.array(x)), lengths, atol=1e-11)
