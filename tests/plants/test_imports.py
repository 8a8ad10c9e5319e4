import numpy as np
import pytest

from sempnbv_cli.errors import InputError
from sempnbv_cli.geometry.types import LabeledMesh
from sempnbv_cli.io.ply import write_labeled_ply
from sempnbv_cli.plants.imports import import_plant, label_from_name, load_imported, read_plant_mesh


def _plant(height_m=0.3):
    """A stem triangle strip, a leaf and a flower, standing on z = 0."""
    v = np.array([[0, 0, 0], [0.01, 0, 0], [0, 0, height_m],
                  [0, 0, height_m / 2], [0.1, 0, height_m / 2], [0.05, 0.04, height_m / 2],
                  [0, 0, height_m], [0.03, 0, height_m], [0, 0.03, height_m]], dtype=np.float64)
    f = np.array([[0, 1, 2], [3, 4, 5], [6, 7, 8]])
    return LabeledMesh(v + [0.5, 0.2, 0.1], f, [1, 2, 3], [0, 1, 2])


def test_ply_import_round_trip(tmp_path):
    src = write_labeled_ply(tmp_path / "src.ply", _plant())
    out, warns = import_plant(src, "my-plant", tmp_path / "lib")
    m = load_imported(out)
    assert warns == []
    assert m.n_faces == 3 and sorted(m.face_labels) == [1, 2, 3]
    lo, _ = m.bounds()
    assert lo[2] == pytest.approx(0.0)  # base at the origin
    assert (out.parent / "my-plant.json").is_file()


def test_a_repeated_name_is_refused_unless_forced(tmp_path):
    out, _ = import_plant(write_labeled_ply(tmp_path / "a.ply", _plant(0.3)), "p", tmp_path / "lib")
    before = out.read_bytes()
    taller = write_labeled_ply(tmp_path / "b.ply", _plant(0.5))
    with pytest.raises(InputError, match=r"p\.ply: a plant named 'p' is already in the library; pass --force"):
        import_plant(taller, "p", tmp_path / "lib")
    assert out.read_bytes() == before
    import_plant(taller, "p", tmp_path / "lib", force=True)
    assert load_imported(out).height_width_m()[0] == pytest.approx(0.5)


def test_scale_and_up_axis(tmp_path):
    mm_y_up = _plant(0.3)
    v = mm_y_up.vertices.astype(np.float64)
    mm_y_up.vertices = (v[:, [0, 2, 1]] * [1, 1, -1] * 1000).astype(np.float32)  # z-up → y-up, in mm
    src = write_labeled_ply(tmp_path / "mm.ply", mm_y_up)
    with pytest.raises(InputError, match="millimetres"):
        import_plant(src, "p", tmp_path / "lib")
    out, _ = import_plant(src, "p", tmp_path / "lib", scale=0.001, up="y")
    h, _ = load_imported(out).height_width_m()
    assert h == pytest.approx(0.3, abs=1e-4)


@pytest.mark.parametrize("mutate, message", [
    ("empty", "empty"),
    ("nolabels", "no 'label' property"),
    ("range", r"labels \[7\] out of range"),
    ("nan", "NaN"),
    ("tiny", "implausible plant height"),
])
def test_bad_plys_are_refused(tmp_path, mutate, message):
    p = tmp_path / "bad.ply"
    m = _plant()
    if mutate == "empty":
        p.write_bytes(b"")
    elif mutate == "nolabels":
        text = write_labeled_ply(tmp_path / "x.ply", m).read_bytes()
        p.write_bytes(text.replace(b"property uchar label\n", b"property uchar unused\n"))
    else:
        if mutate == "range":
            m.face_labels[1] = 7
        elif mutate == "nan":
            m.vertices[4, 1] = np.nan
        elif mutate == "tiny":
            m.vertices *= 0.01
        write_labeled_ply(p, m)
    with pytest.raises(InputError, match=message):
        import_plant(p, "bad", tmp_path / "lib")
    assert not (tmp_path / "lib" / "bad.ply").exists()


def test_organ_names():
    assert label_from_name("Stem_main") == 1
    assert label_from_name("Leaf_1_petal_a") == 3  # OBJ object + group: the group (rightmost) wins
    assert label_from_name("frond_03") == 2
    assert label_from_name("Pot") == 0
    assert label_from_name("mesh_12") is None


def _obj(path, names):
    lines, k = [], 1
    for i, name in enumerate(names):
        z = 0.1 * (i + 1)
        lines += [f"o {name}", f"v 0 0 {z - 0.1}", f"v 0.05 0 {z}", f"v 0 0.05 {z}", f"f {k} {k + 1} {k + 2}"]
        k += 3
    path.write_text("\n".join(lines) + "\n")
    return path


def test_obj_and_glb_groups(tmp_path):
    import trimesh

    src = _obj(tmp_path / "p.obj", ["stem", "leaf_a", "petal"])
    m = read_plant_mesh(src)
    assert sorted(m.face_labels) == [1, 2, 3]
    scene = trimesh.load(src, force="scene", split_objects=True, group_material=False)
    glb = tmp_path / "p.glb"
    scene.export(glb)
    assert sorted(read_plant_mesh(glb).face_labels) == [1, 2, 3]


def test_obj_with_unnamed_parts_needs_default(tmp_path):
    src = _obj(tmp_path / "q.obj", ["stem", "mesh_7"])
    with pytest.raises(InputError, match="mesh_7"):
        read_plant_mesh(src)
    assert sorted(read_plant_mesh(src, default_label=2).face_labels) == [1, 2]
