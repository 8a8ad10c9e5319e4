import numpy as np

from sempnbv_cli.geometry import LabeledMesh, ground_plane_mesh, sample_surface, sample_surface_density


def _two_quads():
    # quad A: 1 × 1 m at z = 0, label 1; quad B: 3 × 1 m at z = 1, label 2
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                  [0, 0, 1], [3, 0, 1], [3, 1, 1], [0, 1, 1]], dtype=float)
    f = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    return LabeledMesh(v, f, [1, 1, 2, 2], [0, 0, 1, 1])


def test_sampling_proportional_to_area():
    pts, faces = sample_surface(_two_quads(), 40000, np.random.default_rng(0), instance_id=3, return_faces=True)
    assert len(pts) == 40000 and np.all(pts.instance == 3)
    assert abs(np.mean(pts.semantic == 2) - 0.75) < 0.01
    on_a = pts.semantic == 1
    np.testing.assert_allclose(pts.xyz[on_a, 2], 0.0)
    np.testing.assert_allclose(pts.xyz[~on_a, 2], 1.0)
    # uniform inside a face: quad B covers x ∈ [0, 3] evenly
    hist = np.histogram(pts.xyz[~on_a, 0], bins=6, range=(0, 3))[0]
    assert hist.min() > 0.9 * hist.mean()
    assert np.all((faces >= 0) & (faces < 4))


def test_label_filter_and_density():
    mesh = _two_quads()
    pts = sample_surface(mesh, 1000, np.random.default_rng(1), labels=[1])
    assert np.all(pts.semantic == 1)
    dense = sample_surface_density(mesh, 100.0, np.random.default_rng(1))
    assert len(dense) == 400


def test_ground_plane_helper():
    g = ground_plane_mesh(half_size_m=2.0)
    assert g.n_faces == 2 and np.all(g.face_labels == 0)
    assert g.surface_area() == 16.0
    np.testing.assert_allclose(g.vertices[:, 2], 0.0)
    a, b, c = g.vertices[g.faces[0]].astype(float)
    assert np.cross(b - a, c - a)[2] > 0                 # normal +z
    assert "albedo_rgb" in g.meta
