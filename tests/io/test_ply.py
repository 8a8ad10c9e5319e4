import numpy as np
import pytest

from sempnbv_cli.errors import InputError
from sempnbv_cli.geometry.types import LabeledMesh
from sempnbv_cli.io.ply import read_labeled_ply, read_ply, write_labeled_ply


def _mesh(rng):
    v = rng.normal(size=(30, 3)).astype(np.float32)
    f = np.stack([rng.permutation(30)[:3] for _ in range(40)]).astype(np.uint32)
    return LabeledMesh(v, f, rng.integers(1, 4, 40), rng.integers(0, 9, 40), "boxwood", 3, "train")


def test_round_trip_is_exact(tmp_path):
    m = _mesh(np.random.default_rng(0))
    p = write_labeled_ply(tmp_path / "m.ply", m)
    r = read_labeled_ply(p)
    np.testing.assert_array_equal(r.vertices, m.vertices)
    np.testing.assert_array_equal(r.faces, m.faces)
    np.testing.assert_array_equal(r.face_labels, m.face_labels)
    np.testing.assert_array_equal(r.face_organ, m.face_organ)
    assert (r.species, r.variant, r.split) == ("boxwood", 3, "train")


def test_vertex_colours_follow_labels(tmp_path):
    m = _mesh(np.random.default_rng(1))
    elements, _ = read_ply(write_labeled_ply(tmp_path / "m.ply", m))
    last = m.faces[-1, 0]
    assert elements["vertex"]["red"][last] in (150, 40, 230)


def test_ascii_polygons_are_triangulated(tmp_path):
    text = """ply
format ascii 1.0
element vertex 4
property float x
property float y
property float z
element face 1
property list uchar int vertex_indices
property uchar label
end_header
0 0 0
1 0 0
1 1 0
0 1 0
4 0 1 2 3 2
"""
    p = tmp_path / "quad.ply"
    p.write_text(text)
    m = read_labeled_ply(p)
    assert m.n_faces == 2 and (m.face_labels == 2).all()
    assert m.surface_area() == pytest.approx(1.0)


def test_big_endian_binary(tmp_path):
    header = (b"ply\nformat binary_big_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
              b"property float z\nelement face 1\nproperty list uchar int vertex_indices\nproperty uchar label\n"
              b"end_header\n")
    body = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=">f4").tobytes()
    body += np.array([3], dtype="u1").tobytes() + np.array([0, 1, 2], dtype=">i4").tobytes()
    body += np.array([1], dtype="u1").tobytes()
    p = tmp_path / "be.ply"
    p.write_bytes(header + body)
    m = read_labeled_ply(p)
    assert m.vertices[1, 0] == 1.0 and m.face_labels[0] == 1


@pytest.mark.parametrize("content, message", [
    (b"", "empty"),
    (b"hello", "not a PLY"),
    (b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
     b"property float z\nend_header\n\x00\x00", "truncated"),
])
def test_corrupt_files_name_the_problem(tmp_path, content, message):
    p = tmp_path / "bad.ply"
    p.write_bytes(content)
    with pytest.raises(InputError, match=message):
        read_labeled_ply(p)


def test_failed_write_keeps_previous_file(tmp_path):
    m = _mesh(np.random.default_rng(2))
    p = write_labeled_ply(tmp_path / "m.ply", m)
    before = p.read_bytes()
    bad = LabeledMesh(m.vertices, m.faces, m.face_labels, m.face_organ)
    bad.faces = None  # breaks in the middle of writing
    with pytest.raises((AttributeError, TypeError)):
        write_labeled_ply(p, bad)
    assert p.read_bytes() == before
    assert [x.name for x in tmp_path.iterdir()] == ["m.ply"]


def test_point_clouds_keep_their_rgb_or_take_organ_colours(tmp_path):
    from sempnbv_cli.geometry.types import LabeledPoints
    from sempnbv_cli.io.ply import LABEL_COLORS, write_points_ply

    rng = np.random.default_rng(2)
    xyz = rng.normal(size=(20, 3)).astype(np.float32)
    sem = rng.integers(0, 4, 20).astype(np.uint8)
    inst = rng.integers(0, 5, 20).astype(np.uint16)
    rgb = rng.integers(0, 256, (20, 3)).astype(np.uint8)
    for colours, expected in ((rgb, rgb), (None, LABEL_COLORS[sem])):
        el, _ = read_ply(write_points_ply(tmp_path / "p.ply", LabeledPoints(xyz, sem, inst, rgb=colours)))
        v = el["vertex"]
        np.testing.assert_array_equal(np.stack([v["red"], v["green"], v["blue"]], 1), expected)
        np.testing.assert_array_equal(np.stack([v["x"], v["y"], v["z"]], 1), xyz)
        np.testing.assert_array_equal(v["label"], sem)
