"""Test helper: write a ROS1 or ROS2 bag of captures with `rosbags` (images, camera info, /tf, /tf_static)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

#: The static world → rig transform of the test bags: the dynamic /tf edge is rig → camera.
T_WORLD_RIG = np.array([[0.0, -1.0, 0.0, 0.3], [1.0, 0.0, 0.0, -0.2], [0.0, 0.0, 1.0, 0.9], [0.0, 0.0, 0.0, 1.0]])
ENCODING = {np.dtype(np.uint8): ("mono8", 1), np.dtype(np.float32): ("32FC1", 4), np.dtype(np.uint16): ("16UC1", 2)}


class _Msgs:
    """Message builders of one typestore (ROS1 Noetic or ROS2 Humble)."""

    def __init__(self, ros1: bool) -> None:
        from rosbags.typesys import Stores, get_typestore

        self.ros1 = ros1
        self.ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
        if "tf2_msgs/msg/TFMessage" not in self.ts.types:     # Noetic's store lacks tf2_msgs
            from rosbags.typesys import get_types_from_msg

            self.ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                                "tf2_msgs/msg/TFMessage"))
        self.t = self.ts.types

    def header(self, t_ns: int, frame: str):
        stamp = self.t["builtin_interfaces/msg/Time"](sec=t_ns // 10**9, nanosec=t_ns % 10**9)
        H = self.t["std_msgs/msg/Header"]
        return H(seq=0, stamp=stamp, frame_id=frame) if self.ros1 else H(stamp=stamp, frame_id=frame)

    def image(self, t_ns: int, img: np.ndarray):
        img = np.ascontiguousarray(img)
        if img.ndim == 3:
            enc, size = "rgb8", 3
        else:
            enc, size = ENCODING[img.dtype]
        return self.t["sensor_msgs/msg/Image"](header=self.header(t_ns, "cam"), height=img.shape[0],
                                               width=img.shape[1], encoding=enc, is_bigendian=0,
                                               step=img.shape[1] * size, data=img.view(np.uint8).reshape(-1))

    def camera_info(self, t_ns: int, K: np.ndarray, w: int, h: int):
        roi = self.t["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        P = np.hstack([K, np.zeros((3, 1))]).reshape(-1)
        arrays = {"D": np.zeros(5), "K": np.asarray(K, float).reshape(-1), "R": np.eye(3).reshape(-1), "P": P}
        if not self.ros1:
            arrays = {k.lower(): v for k, v in arrays.items()}
        return self.t["sensor_msgs/msg/CameraInfo"](header=self.header(t_ns, "cam"), height=h, width=w,
                                                    distortion_model="plumb_bob", binning_x=0, binning_y=0, roi=roi,
                                                    **arrays)

    def tf(self, t_ns: int, parent: str, child: str, T: np.ndarray):
        q = Rotation.from_matrix(T[:3, :3]).as_quat()
        t = self.t
        xyz = t["geometry_msgs/msg/Vector3"](x=T[0, 3], y=T[1, 3], z=T[2, 3])
        quat = t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])
        tr = t["geometry_msgs/msg/Transform"](translation=xyz, rotation=quat)
        ts = t["geometry_msgs/msg/TransformStamped"](header=self.header(t_ns, parent), child_frame_id=child,
                                                     transform=tr)
        return t["tf2_msgs/msg/TFMessage"](transforms=[ts])

    def serialize(self, msg) -> bytes:
        return (self.ts.serialize_ros1 if self.ros1 else self.ts.serialize_cdr)(msg, msg.__msgtype__)


def write_bag(path: Path, captures: list[dict], K: np.ndarray, ros1: bool = False, tf_offset_ns: int = 0,
              camera_info: bool = True) -> Path:
    """A bag at `path` (ROS1: a .bag file; ROS2: a folder) with, per capture {T_world_cam, topic: image …} at
    t = 1 s, 2 s …: each image on its topic, the camera info, and /tf rig → cam (tf_offset_ns later); /tf_static
    world → rig once."""
    m = _Msgs(ros1)
    if ros1:
        from rosbags.rosbag1 import Writer
        writer = Writer(path)
    else:
        from rosbags.rosbag2 import Writer
        writer = Writer(path, version=8)
    with writer:
        conns: dict[str, object] = {}

        def put(topic: str, t_ns: int, msg) -> None:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msg.__msgtype__, typestore=m.ts)
            writer.write(conns[topic], t_ns, m.serialize(msg))

        put("/tf_static", 10**9 // 2, m.tf(10**9 // 2, "world", "rig", T_WORLD_RIG))
        for i, cap in enumerate(captures):
            t_ns = (i + 1) * 10**9
            T_rig_cam = np.linalg.inv(T_WORLD_RIG) @ np.asarray(cap["T_world_cam"])
            put("/tf", t_ns + tf_offset_ns, m.tf(t_ns + tf_offset_ns, "rig", "cam_optical", T_rig_cam))
            shape = None
            for topic, img in cap.items():
                if topic != "T_world_cam":
                    put(topic, t_ns, m.image(t_ns, img))
                    shape = img.shape
            if camera_info:
                put("/cam/camera_info", t_ns, m.camera_info(t_ns, K, shape[1], shape[0]))
    return path
