"""import-bag's pieces: image encodings, the /tf chain, pairing of stereo pairs and millimetre depth in bags written
with rosbags (ROS1 and ROS2)."""

import json
from types import SimpleNamespace

import numpy as np
import pytest

from sempnbv_cli.config.robot import BagConfig, FuseConfig
from sempnbv_cli.errors import InputError
from sempnbv_cli.sensors.poses import look_at
from sempnbv_cli.sessions.rosbag import TfTree, image_array, import_bag, pair_captures
from tests.sessions.bags import T_WORLD_RIG, write_bag

K = np.array([[40.0, 0.0, 20.0], [0.0, 40.0, 15.0], [0.0, 0.0, 1.0]])
T_CAM = look_at(np.array([0.1, 0.2, 0.5]), np.zeros(3))


def _img(data: np.ndarray, encoding: str, big: bool = False):
    h, w = data.shape[:2]
    raw = data.astype(data.dtype.newbyteorder(">" if big else "<")).tobytes()
    step = len(raw) // h + 4           # padded rows
    rows = np.zeros((h, step), np.uint8)
    rows[:, :len(raw) // h] = np.frombuffer(raw, np.uint8).reshape(h, -1)
    return SimpleNamespace(encoding=encoding, is_bigendian=int(big), height=h, width=w, step=step,
                           data=rows.reshape(-1))


def test_image_encodings_decode_to_rgb_and_native_dtypes():
    rgb = np.random.default_rng(0).integers(0, 255, (3, 4, 3)).astype(np.uint8)
    assert np.array_equal(image_array(_img(rgb[..., ::-1].copy(), "bgr8"), "/l"), rgb)
    depth = np.arange(12, dtype=np.float32).reshape(3, 4) / 10
    assert np.array_equal(image_array(_img(depth, "32FC1", big=True), "/d"), depth)
    mm = np.arange(12, dtype=np.uint16).reshape(3, 4) * 100
    assert np.array_equal(image_array(_img(mm, "16UC1"), "/d"), mm)
    with pytest.raises(InputError, match="yuv422"):
        image_array(_img(mm, "yuv422"), "/d")


def _tf(parent, child, T, t_ns=0):
    from scipy.spatial.transform import Rotation

    q = Rotation.from_matrix(T[:3, :3]).as_quat()
    stamp = SimpleNamespace(sec=t_ns // 10**9, nanosec=t_ns % 10**9)
    tr = SimpleNamespace(translation=SimpleNamespace(x=T[0, 3], y=T[1, 3], z=T[2, 3]),
                         rotation=SimpleNamespace(x=q[0], y=q[1], z=q[2], w=q[3]))
    return SimpleNamespace(transforms=[SimpleNamespace(header=SimpleNamespace(frame_id=parent, stamp=stamp),
                                                       child_frame_id=child, transform=tr)])


def test_the_tf_chain_composes_static_and_nearest_dynamic_edges():
    tree = TfTree()
    tree.add(_tf("/world", "rig", T_WORLD_RIG), static=True)
    T_rig_cam = np.linalg.inv(T_WORLD_RIG) @ T_CAM
    tree.add(_tf("rig", "cam", np.eye(4), 0), static=False)
    tree.add(_tf("rig", "cam", T_rig_cam, 10**9), static=False)
    assert np.allclose(tree.lookup("world", "cam", 10**9 + 1000, 0.001), T_CAM, atol=1e-12)
    with pytest.raises(InputError, match="tolerance"):
        tree.lookup("world", "cam", 10**9 // 2, 0.001)
    with pytest.raises(InputError, match="'map': no such frame"):
        tree.lookup("map", "cam", 0, 0.001)


@pytest.mark.parametrize("ros1", [False, True])
def test_a_stereo_bag_and_a_millimetre_depth_bag_import_into_sessions(tmp_path, ros1):
    rng = np.random.default_rng(1)
    left = rng.integers(0, 255, (30, 40, 3)).astype(np.uint8)
    right = np.roll(left, -4, axis=1)
    depth_mm = np.full((30, 40), 400, np.uint16)
    caps = [{"T_world_cam": T_CAM, "/l": left, "/r": right, "/d": depth_mm}]
    bag = write_bag(tmp_path / ("b.bag" if ros1 else "b"), caps, K, ros1)
    common = {"camera_info": "/cam/camera_info", "tf_frame": "cam_optical"}
    [pair] = pair_captures(bag, BagConfig(left="/l", right="/r", **common))
    assert np.array_equal(pair["left"], left) and np.array_equal(pair["right"], right)
    assert np.array_equal(pair["K"], K) and pair["stamp_s"] == 1.0 and "depth_m" not in pair
    res = import_bag(bag, tmp_path / "depth", BagConfig(depth="/d", **common), FuseConfig())
    assert (res.fused, res.duplicates) == (1, 0)
    rec = json.loads((tmp_path / "depth" / "captures" / "0000" / "capture.json").read_text())
    assert rec["source"] == "depth_m" and rec["stamp_s"] == 1.0
    assert np.allclose(np.load(tmp_path / "depth" / "captures" / "0000" / "depth.npy"), 0.4)
    with pytest.raises(InputError, match="right"):
        pair_captures(bag, BagConfig(left="/l", **common))
