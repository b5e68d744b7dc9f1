import numpy as np

from flashtex.mesh.normals import vertex_normals
from flashtex.mesh.tangents import vertex_tangents

QUAD = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
QUAD_T = np.array([[0, 1, 2], [0, 2, 3]])


def frames(v_uv):
    n = vertex_normals(QUAD, QUAD_T)
    t = vertex_tangents(QUAD, n, v_uv, QUAD_T)
    b = np.cross(n, t[:, :3]) * t[:, 3:]
    return n, t, b


def test_tangent_follows_u_and_bitangent_points_up_the_image():
    # glTF UVs: world +y is image up, i.e. v decreasing.
    n, t, b = frames(np.array([[0.0, 1], [1, 1], [1, 0], [0, 0]]))
    np.testing.assert_allclose(n, [[0, 0, 1]] * 4, atol=1e-6)
    np.testing.assert_allclose(t[:, :3], [[1, 0, 0]] * 4, atol=1e-6)
    np.testing.assert_allclose(t[:, 3], 1.0)
    np.testing.assert_allclose(b, [[0, 1, 0]] * 4, atol=1e-6)


def test_mirrored_uvs_flip_handedness():
    n, t, b = frames(np.array([[0.0, 0], [1, 0], [1, 1], [0, 1]]))  # v increases with world y
    np.testing.assert_allclose(t[:, 3], -1.0)
    np.testing.assert_allclose(b, [[0, -1, 0]] * 4, atol=1e-6)


def test_degenerate_uvs_give_a_unit_perpendicular_tangent():
    n = vertex_normals(QUAD, QUAD_T)
    t = vertex_tangents(QUAD, n, np.zeros((4, 2)), QUAD_T)
    np.testing.assert_allclose(np.linalg.norm(t[:, :3], axis=1), 1.0, atol=1e-6)
    np.testing.assert_allclose((t[:, :3] * n).sum(1), 0.0, atol=1e-6)
