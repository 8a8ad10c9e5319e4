"""`sempnbv import-bag`: a recorded ROS1 or ROS2 bag (images, camera info, /tf) into a session (docs/robot.md).

Read with the pure-Python `rosbags` package. Every message on the reference topic (the left image, else the
depth image) is one capture: the other image topics are paired with it by header timestamp (the nearest message,
at most `tolerance_s` away), the camera info is its topic's nearest message, and `T_world_cam` is the /tf chain
from `world_frame` to `tf_frame` (the camera's optical frame, OpenCV axes as in ROS) at that time, each dynamic
edge from its nearest transform within the tolerance (/tf_static edges hold at every time). Everything is decoded
and checked before the first capture is fused, so a bad bag changes nothing in the session; a capture whose stamp
the session already holds is skipped, so a killed import resumes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sempnbv_cli.config.robot import BagConfig, FuseConfig
from sempnbv_cli.errors import InputError
from sempnbv_cli.sessions.session import Session, check_capture

#: sensor_msgs/Image encodings read: numpy dtype and channels.
ENCODINGS: dict[str, tuple[str, int]] = {
    "rgb8": ("u1", 3), "bgr8": ("u1", 3), "mono8": ("u1", 1), "8uc1": ("u1", 1), "8uc3": ("u1", 3),
    "mono16": ("u2", 1), "16uc1": ("u2", 1), "32fc1": ("f4", 1),
}
TF_TOPICS = ("/tf", "/tf_static")
#: The image topics of a capture, by BagConfig field → Session.fuse argument.
IMAGE_FIELDS = {"left": "left", "right": "right", "depth": "depth_m", "labels": "semantic",
                "target_mask": "target_mask", "obstacle_mask": "obstacle_mask"}


@dataclass
class BagImport:
    """What import-bag did: captures fused now and captures the session held already."""

    fused: int
    duplicates: int


def _stamp_ns(msg: Any) -> int:
    stamp = msg.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(getattr(stamp, "nanosec", getattr(stamp, "nsec", 0)))


def image_array(msg: Any, topic: str) -> np.ndarray:
    """A sensor_msgs/Image as (H,W) or (H,W,3) RGB, of the encoding's dtype."""
    enc = str(msg.encoding).lower()
    if enc not in ENCODINGS:
        raise InputError(f"{topic}: image encoding {msg.encoding!r} not supported ({', '.join(ENCODINGS)})")
    kind, ch = ENCODINGS[enc]
    dtype = np.dtype(kind).newbyteorder(">" if msg.is_bigendian else "<")
    h, w = int(msg.height), int(msg.width)
    raw = np.frombuffer(np.asarray(msg.data, np.uint8).tobytes(), np.uint8)
    if int(msg.step) < w * ch * dtype.itemsize or len(raw) < h * int(msg.step):
        raise InputError(f"{topic}: image data shorter than height × step")
    rows = raw[:h * int(msg.step)].reshape(h, int(msg.step))[:, :w * ch * dtype.itemsize]
    img = np.ascontiguousarray(rows).view(dtype).reshape(h, w, ch).astype(dtype.newbyteorder("="))
    img = img[..., 0] if ch == 1 else img
    if enc == "bgr8":
        img = img[..., ::-1].copy()
    return img


def _transform(tf: Any) -> np.ndarray:
    """geometry_msgs/Transform → (4,4) float64 (quaternion x, y, z, w)."""
    from scipy.spatial.transform import Rotation

    q, t = tf.rotation, tf.translation
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
    T[:3, 3] = [t.x, t.y, t.z]
    return T


class TfTree:
    """The /tf and /tf_static edges of a bag: child frame → (parent, static transform or timed samples)."""

    def __init__(self) -> None:
        self.parent: dict[str, str] = {}
        self.static: dict[str, np.ndarray] = {}
        self.samples: dict[str, list[tuple[int, np.ndarray]]] = {}

    def add(self, msg: Any, static: bool) -> None:
        for tr in msg.transforms:
            parent, child = tr.header.frame_id.lstrip("/"), tr.child_frame_id.lstrip("/")
            self.parent[child] = parent
            if static:
                self.static[child] = _transform(tr.transform)
            else:
                self.samples.setdefault(child, []).append((_stamp_ns(tr), _transform(tr.transform)))

    def frames(self) -> set[str]:
        return set(self.parent) | set(self.parent.values())

    def lookup(self, world: str, frame: str, t_ns: int, tolerance_s: float) -> np.ndarray:
        """T_world_frame (4,4) at t_ns; InputError for an unknown frame, a broken chain or a gap in /tf."""
        for name, f in (("import_bag.world_frame", world), ("import_bag.tf_frame", frame)):
            if f not in self.frames():
                raise InputError(f"{name} = {f!r}: no such frame in /tf (frames: {', '.join(sorted(self.frames()))})")
        T, f = np.eye(4), frame
        while f != world:
            if f not in self.parent:
                raise InputError(f"import_bag.tf_frame = {frame!r}: /tf has no chain from {world!r} to it")
            if f in self.static:
                edge = self.static[f]
            else:
                stamps = np.array([s for s, _ in self.samples[f]])
                i = int(np.argmin(np.abs(stamps - t_ns)))
                gap_s = abs(int(stamps[i]) - t_ns) / 1e9
                if gap_s > tolerance_s:
                    raise InputError(f"/tf {self.parent[f]} → {f}: nearest transform {gap_s:.3f} s from the image "
                                     f"at {t_ns / 1e9:.3f} s, above import_bag.tolerance_s = {tolerance_s}")
                edge = self.samples[f][i][1]
            T, f = edge @ T, self.parent[f]
        return T


def _read(bag: Path, cfg: BagConfig) -> tuple[dict[str, list[tuple[int, Any]]], list[tuple[int, Any]], TfTree]:
    """The bag's messages: per image topic (stamp ns, message), the camera infos, the /tf tree."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    topics = {f: getattr(cfg, f) for f in IMAGE_FIELDS if getattr(cfg, f)}
    if not cfg.camera_info:
        raise InputError("import_bag.camera_info: no camera info topic given (--camera-info TOPIC)")
    if not cfg.tf_frame:
        raise InputError("import_bag.tf_frame: no camera frame given (--tf-frame FRAME)")
    if not bag.exists():
        raise InputError(f"{bag}: bag not found")
    reader = AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
    try:
        reader.open()
    except Exception as e:     # rosbags raises its own error types per format
        raise InputError(f"{bag}: not a readable ROS1/ROS2 bag ({e})") from None
    try:
        have = {c.topic for c in reader.connections}
        for field, topic in [*topics.items(), ("camera_info", cfg.camera_info)]:
            if topic not in have:
                raise InputError(f"import_bag.{field} = {topic!r}: no such topic in {bag} (topics: "
                                 f"{', '.join(sorted(have))})")
        wanted = {*topics.values(), cfg.camera_info, *TF_TOPICS}
        by_topic: dict[str, list[tuple[int, Any]]] = {t: [] for t in topics.values()}
        infos: list[tuple[int, Any]] = []
        tree = TfTree()
        for conn, _t, raw in reader.messages([c for c in reader.connections if c.topic in wanted]):
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic in TF_TOPICS:
                tree.add(msg, static=conn.topic == "/tf_static")
            elif conn.topic == cfg.camera_info:
                infos.append((_stamp_ns(msg), msg))
            else:
                by_topic[conn.topic].append((_stamp_ns(msg), msg))
    finally:
        reader.close()
    if not infos:
        raise InputError(f"import_bag.camera_info = {cfg.camera_info!r}: the topic has no message (missing camera "
                         "info)")
    return by_topic, infos, tree


def _nearest(items: list[tuple[int, Any]], t_ns: int) -> tuple[Any, float]:
    stamps = np.array([s for s, _ in items])
    i = int(np.argmin(np.abs(stamps - t_ns)))
    return items[i][1], abs(int(stamps[i]) - t_ns) / 1e9


def pair_captures(bag: Path, cfg: BagConfig) -> list[dict[str, Any]]:
    """The bag's captures, paired and decoded: per reference message a dict of Session.fuse arguments
    (T_world_cam, K, images, stamp_s); errors name the topic, frame or gap."""
    by_topic, infos, tree = _read(bag, cfg)
    ref_field = "left" if cfg.left else "depth" if cfg.depth else None
    if ref_field is None:
        raise InputError("import_bag: give the left (and right) image topic or the depth topic")
    if cfg.left and not cfg.right:
        raise InputError("import_bag.right: a left image topic needs the right one")
    ref_topic = getattr(cfg, ref_field)
    captures = []
    for t_ns, ref_msg in by_topic[ref_topic]:
        args: dict[str, Any] = {IMAGE_FIELDS[ref_field]: image_array(ref_msg, ref_topic), "stamp_s": t_ns / 1e9}
        for field, arg in IMAGE_FIELDS.items():
            topic = getattr(cfg, field)
            if not topic or field == ref_field:
                continue
            if not by_topic[topic]:
                raise InputError(f"import_bag.{field} = {topic!r}: the topic has no message")
            msg, gap_s = _nearest(by_topic[topic], t_ns)
            if gap_s > cfg.tolerance_s:
                raise InputError(f"{topic}: nearest message {gap_s:.3f} s from {ref_topic} at {t_ns / 1e9:.3f} s, "
                                 f"above import_bag.tolerance_s = {cfg.tolerance_s}")
            args[arg] = image_array(msg, topic)
        if "depth_m" in args and args["depth_m"].dtype == np.uint16:     # 16UC1: millimetres (REP 118)
            args["depth_m"] = args["depth_m"].astype(np.float32) * np.float32(0.001)
        info, _gap = _nearest(infos, t_ns)
        k = getattr(info, "k", None)
        args["K"] = np.asarray(k if k is not None else info.K, np.float64).reshape(3, 3)
        args["T_world_cam"] = tree.lookup(cfg.world_frame.lstrip("/"), cfg.tf_frame.lstrip("/"), t_ns,
                                          cfg.tolerance_s)
        captures.append(args)
    if not captures:
        raise InputError(f"{ref_topic}: the topic has no message")
    return captures


def import_bag(bag: str | Path, session_dir: str | Path, cfg: BagConfig, fuse_cfg: FuseConfig) -> BagImport:
    """Fuse every capture of `bag` into the session at `session_dir` (all checked first; known stamps skipped)."""
    bag = Path(bag)
    captures = pair_captures(bag, cfg)
    names = {arg: getattr(cfg, field) for field, arg in IMAGE_FIELDS.items() if getattr(cfg, field)}
    names["T_world_cam"] = f"/tf {cfg.world_frame} → {cfg.tf_frame}"
    names["K"] = str(cfg.camera_info)
    for c in captures:
        images = {k: v for k, v in c.items() if k not in ("T_world_cam", "K", "stamp_s")}
        check_capture(c["T_world_cam"], c["K"], {a: images.get(a) for a in (
            "depth_m", "disparity_px", "left", "right", "semantic", "target_mask", "obstacle_mask")}, names)
    session = Session.open(session_dir, fuse_cfg)
    known = {e.get("stamp_s") for e in session.manifest["captures"]}
    fused = dup = 0
    for c in captures:
        if c["stamp_s"] in known:
            dup += 1
            continue
        res = session.fuse(names=names, **c)
        dup += int(res.duplicate)
        fused += int(not res.duplicate)
    return BagImport(fused, dup)
