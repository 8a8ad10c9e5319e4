"""Properties of the pinnate frond builder: envelope, rachis curve, pinna / pinnule counts and
placement, acroscopic mirroring, determinism."""

import numpy as np

from sempnbv_cli.geometry.types import LEAF, STEM
from sempnbv_cli.plants.builder import MeshBuilder
from sempnbv_cli.plants.fronds import FrondSpec, add_frond, arching_rachis, bell_envelope
from sempnbv_cli.plants.leaves import blade, elliptic

PINNA = blade(1.0, 0.3, elliptic(), nu=5, nv=1)


def _frond(spec: FrondSpec, seed: int = 0, template=PINNA):
    path, lateral = arching_rachis(0.5, 0.3, np.radians(20), np.radians(60), n=30)
    b = MeshBuilder()
    info = add_frond(b, path, lateral, spec, template, np.random.default_rng(seed))
    return b.build(), info, path


def _organs(mesh, label):
    return np.unique(mesh.face_organ[mesh.face_labels == label])


def test_bell_envelope_shape():
    u = np.linspace(0, 1, 201)
    e = bell_envelope(u, peak=0.35, base=0.5, tip=0.1)
    assert np.isclose(e[0], 0.5) and np.isclose(e[-1], 0.1)
    assert np.isclose(e.max(), 1.0) and abs(u[np.argmax(e)] - 0.35) < 0.01
    k = np.argmax(e)
    assert np.all(np.diff(e[: k + 1]) >= -1e-12) and np.all(np.diff(e[k:]) <= 1e-12)


def test_arching_rachis_length_start_and_frame():
    base = np.array([0.01, 0.0, 0.005])
    path, lateral = arching_rachis(0.6, 1.0, np.radians(25), np.radians(140), n=40, base_xyz=base)
    assert np.allclose(path[0], base)
    assert abs(np.linalg.norm(np.diff(path, axis=0), axis=1).sum() - 0.6) < 0.006
    d0 = (path[1] - path[0]) / np.linalg.norm(path[1] - path[0])
    assert abs(np.degrees(np.arccos(d0[2])) - 25) < 2.5
    # a bend past horizontal makes the tip descend (pendant frond)
    assert path[-1, 2] < path[:, 2].max() - 0.05
    tan = np.gradient(path, axis=0)
    assert np.allclose(lateral[:, 2], 0) and np.abs(np.sum(tan * lateral, axis=1)).max() < 1e-9


def test_once_pinnate_counts_and_envelope():
    spec = FrondSpec(n_pairs=25, pinna_length_m=0.05, peak=0.4, jitter_length=0.0)
    mesh, info, path = _frond(spec)
    assert info.n_pinnae == 50 and info.n_pinnules == 0
    assert len(_organs(mesh, LEAF)) == 50 and len(_organs(mesh, STEM)) == 1
    assert set(np.unique(mesh.face_labels)) == {STEM, LEAF}
    # (the builder may drop a sliver at the tip of the smallest pinnae)
    assert 0.98 * 50 * len(PINNA[1]) <= (mesh.face_labels == LEAF).sum() <= 50 * len(PINNA[1])
    # longest pinnae sit near the envelope peak; the lowest and apical ones are shorter
    assert abs(info.pinna_u[np.argmax(info.pinna_length_m)] - 0.4) < 0.08
    order = np.argsort(info.pinna_u)
    assert info.pinna_length_m[order[-1]] < 0.3 * info.pinna_length_m.max()
    assert info.pinna_length_m[order[0]] < 0.75 * info.pinna_length_m.max()
    # every pinna starts on the rachis, above the bare stipe
    d = np.linalg.norm(info.pinna_base_xyz[:, None, :] - path[None, :, :], axis=2).min(axis=1)
    assert d.max() < 0.01
    assert info.pinna_u.min() >= 0 and info.pinna_u.max() < 1
    assert np.all(np.isfinite(mesh.vertices))


def test_bipinnate_pinnule_counts_follow_pinna_length():
    spec = FrondSpec(n_pairs=12, pinna_length_m=0.06, pinnules_per_side=8)
    mesh, info, _ = _frond(spec)
    n_k = np.clip(np.rint(8 * info.pinna_length_m / info.pinna_length_m.max()), 1, 8)
    # two ranks of pinnules plus one terminal pinnule per pinna
    assert info.n_pinnules == int((2 * n_k + 1).sum())
    assert len(_organs(mesh, LEAF)) == info.n_pinnules
    # one rachis tube plus one costa per pinna
    assert len(_organs(mesh, STEM)) == 1 + info.n_pinnae
    assert (2 * n_k + 1).max() == 17


def test_acroscopic_half_faces_the_apex_on_both_ranks():
    # half-blade template: only the +y side, so its centroid marks where +y went
    v, f = PINNA
    half = v[:, 1] >= -1e-12
    keep = np.all(half[f], axis=1)
    spec = FrondSpec(n_pairs=10, pinna_angle_base=np.pi / 2, pinna_angle_tip=np.pi / 2,
                     pinna_elevation=0.0, jitter_angle=0.0, jitter_length=0.0)
    mesh, info, path = _frond(spec, template=(v, f[keep]))
    leaf = mesh.face_labels == LEAF
    tan = np.gradient(path, axis=0)
    for organ in np.unique(mesh.face_organ[leaf]):
        pts = mesh.vertices[mesh.faces[(mesh.face_organ == organ) & leaf]].reshape(-1, 3)
        centroid = pts.mean(axis=0)
        i = np.argmin(np.linalg.norm(path - centroid, axis=1))
        # the template's attachment vertex sits exactly on this pinna's base point
        gap = np.linalg.norm(info.pinna_base_xyz[:, None] - pts[None], axis=2).min(axis=1)
        assert gap.min() < 1e-5
        base = info.pinna_base_xyz[np.argmin(gap)]
        assert np.dot(centroid - base, tan[i]) > 0, organ


def test_frond_is_deterministic():
    spec = FrondSpec(n_pairs=15, pinnules_per_side=5)
    a, _, _ = _frond(spec, seed=3)
    b, _, _ = _frond(spec, seed=3)
    c, _, _ = _frond(spec, seed=4)
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)
    assert not np.array_equal(a.vertices, c.vertices)
