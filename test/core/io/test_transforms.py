"""The static transform tree: rotations against hand-written matrices, chains in both directions, misses."""

import math

import numpy as np
import pytest

from radarsfd_core.io.transforms import (
    StaticTransformTree,
    TransformLookupError,
    matrix_from_quaternion,
    matrix_from_rpy,
    rpy_from_matrix,
    transform_from_quaternion,
    transform_from_xyz_rpy,
    transform_points,
)


def test_rotations_match_hand_written_matrices():
    yaw90 = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]], float)
    np.testing.assert_allclose(matrix_from_rpy(0, 0, math.pi / 2), yaw90, atol=1e-12)
    s = math.sin(math.pi / 4)
    np.testing.assert_allclose(matrix_from_quaternion(0, 0, s, s), yaw90, atol=1e-12)
    roll90 = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], float)  # y -> z
    np.testing.assert_allclose(matrix_from_rpy(math.pi / 2, 0, 0), roll90, atol=1e-12)
    np.testing.assert_allclose(matrix_from_quaternion(2 * s, 0, 0, 2 * s), roll90, atol=1e-12)  # normalised first
    pitch90 = np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]], float)  # x -> -z
    np.testing.assert_allclose(matrix_from_rpy(0, math.pi / 2, 0), pitch90, atol=1e-12)
    rpy = (0.3, -0.2, 2.5)
    np.testing.assert_allclose(rpy_from_matrix(matrix_from_rpy(*rpy)), rpy, atol=1e-12)
    # fixed axes: roll first, then pitch, then yaw
    np.testing.assert_allclose(matrix_from_rpy(*rpy), matrix_from_rpy(0, 0, 2.5) @ matrix_from_rpy(0, -0.2, 0)
                               @ matrix_from_rpy(0.3, 0, 0), atol=1e-12)
    with pytest.raises(ValueError, match="quaternion"):
        matrix_from_quaternion(0, 0, 0, 0)


def test_chain_through_a_common_parent_in_both_directions():
    tree = StaticTransformTree()
    tree.add("base_link", "radar", transform_from_xyz_rpy((0.1, 0.0, 0.2)))
    tree.add("/base_link", "velodyne", transform_from_quaternion((0.3, 0.5, 0.25), (0, 0, math.sin(math.pi / 4), math.cos(math.pi / 4))))
    p_lidar = np.array([[1.0, 2.0, 3.0]])
    t = tree.lookup("radar", "/velodyne")
    # velodyne -> base_link: (x, y, z) -> (-y, x, z) + (0.3, 0.5, 0.25); base_link -> radar: - (0.1, 0, 0.2)
    np.testing.assert_allclose(transform_points(t, p_lidar), [[-2.0 + 0.2, 1.0 + 0.5, 3.0 + 0.05]], atol=1e-12)
    np.testing.assert_allclose(tree.lookup("velodyne", "radar") @ t, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(tree.lookup("radar", "radar"), np.eye(4))
    assert tree.frames == {"base_link", "radar", "velodyne"} and tree.can_transform("velodyne", "radar")


def test_unjoined_frames_are_a_lookup_error_and_a_later_parent_replaces_the_first():
    tree = StaticTransformTree()
    tree.add("base_link", "radar", np.eye(4))
    tree.add("map", "beacon", np.eye(4))
    with pytest.raises(TransformLookupError, match="no chain"):
        tree.lookup("radar", "beacon")
    with pytest.raises(TransformLookupError, match=r"\['lidar'\] are not in the transform tree"):
        tree.lookup("radar", "lidar")
    assert not tree.can_transform("radar", "lidar")
    tree.add("map", "radar", transform_from_xyz_rpy((1, 0, 0)))  # tf2: one parent per child
    np.testing.assert_allclose(tree.lookup("beacon", "radar")[:3, 3], [1, 0, 0])
    with pytest.raises(ValueError, match="own parent"):
        tree.add("radar", "radar", np.eye(4))
