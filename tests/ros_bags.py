"""Write a trial into a ROS bag (ROS 1, ROS 2 SQLite or ROS 2 MCAP) with rosbags, as a robot's
recorder would: WrenchStamped and PoseStamped with header stamps, String skill names."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

EPOCH_NS = 1_700_000_000_123_456_789   # the bag's clock at the trial's t = 0
STORAGES = ("ros1", "sqlite3", "mcap")


def _typestore(storage):
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg
    ts = get_typestore(Stores.ROS1_NOETIC if storage == "ros1" else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in ts.types:   # ROS 1's /tf type, absent from rosbags' Noetic store
        ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    return ts


def write_bag(path: Path, storage: str, t, wrench, pose, skills=(), wrench_topic="/ft/wrench",
              pose_topic="/arm/pose", skill_topic="/task/skill", wrench_type=None, received=None,
              pose_start=0, pose_as_tf=False, compression=None) -> Path:
    """skills: [(name, start_s)]; received: the wrench messages' receive times (s), by default
    1 us after their stamps (the pose messages' 1 us after those); pose_start: the first row with a pose message (an arm's node that
    started after the sensor's); pose_as_tf: the pose as the transform base -> tool0 of a
    tf2_msgs/TFMessage topic, beside base -> shoulder_link (as a robot driver publishes /tf);
    compression: ROS 1 "lz4" or "bz2" chunks, ROS 2 "file" or "message" zstd; returns the path to
    give the importer."""
    ts = _typestore(storage)
    T = ts.types
    ros1 = storage == "ros1"

    def header(t_s):
        ns = EPOCH_NS + int(round(t_s * 1e9))
        stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        if ros1:
            return T["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id="base")
        return T["std_msgs/msg/Header"](stamp=stamp, frame_id="base")

    V3, Point, Quat = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]
    serialize = ts.serialize_ros1 if ros1 else ts.serialize_cdr
    if ros1:
        from rosbags.rosbag1 import Writer
        writer = Writer(path)
        if compression:
            writer.set_compression(Writer.CompressionFormat[compression.upper()])
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        writer = Writer(path, version=8, storage_plugin=plugin)
        if compression:
            from rosbags.rosbag2.writer import CompressionFormat, CompressionMode
            writer.set_compression(CompressionMode[compression.upper()], CompressionFormat.ZSTD)
    wtype = wrench_type or "geometry_msgs/msg/WrenchStamped"
    with writer:
        cw = writer.add_connection(wrench_topic, wtype, typestore=ts)
        ptype = "tf2_msgs/msg/TFMessage" if pose_as_tf else "geometry_msgs/msg/PoseStamped"
        cp = writer.add_connection(pose_topic, ptype, typestore=ts)
        cs = writer.add_connection(skill_topic, "std_msgs/msg/String", typestore=ts)
        # scipy 1.15 and older refuse an empty stack of rotations (an empty bag)
        quats = Rotation.from_euler("ZYX", np.asarray(pose)[:, [5, 4, 3]]).as_quat() if len(pose) else np.zeros((0, 4))
        msgs = []
        for i, t_s in enumerate(t):
            w = wrench[i]
            ns = EPOCH_NS + int(round(t_s * 1e9))
            body = T["geometry_msgs/msg/Wrench"](force=V3(x=w[0], y=w[1], z=w[2]), torque=V3(x=w[3], y=w[4], z=w[5]))
            if wtype == "geometry_msgs/msg/WrenchStamped":
                msg = T[wtype](header=header(t_s), wrench=body)
            elif wtype == "geometry_msgs/msg/Wrench":   # unstamped
                msg = body
            else:   # a wrong type on the wrench topic
                msg = T[wtype](header=header(t_s), pose=T["geometry_msgs/msg/Pose"](
                    position=Point(x=0.0, y=0.0, z=0.0), orientation=Quat(x=0.0, y=0.0, z=0.0, w=1.0)))
            rx = ns + 1000 if received is None else EPOCH_NS + int(round(received[i] * 1e9))
            msgs.append((rx, cw, serialize(msg, wtype)))
            if i < pose_start:
                continue
            p, q = pose[i], quats[i]
            if pose_as_tf:
                def transform(child, xyz, quat):
                    tf = T["geometry_msgs/msg/Transform"](translation=V3(x=xyz[0], y=xyz[1], z=xyz[2]),
                                                          rotation=Quat(x=quat[0], y=quat[1], z=quat[2], w=quat[3]))
                    return T["geometry_msgs/msg/TransformStamped"](header=header(t_s), child_frame_id=child,
                                                                   transform=tf)
                pmsg = T[ptype](transforms=[transform("shoulder_link", [0.0, 0.0, 0.1], [0.0, 0.0, 0.0, 1.0]),
                                            transform("tool0", p, q)])
            else:
                pmsg = T[ptype](header=header(t_s), pose=T["geometry_msgs/msg/Pose"](
                    position=Point(x=p[0], y=p[1], z=p[2]), orientation=Quat(x=q[0], y=q[1], z=q[2], w=q[3])))
            msgs.append((rx + 1000, cp, serialize(pmsg, ptype)))
        for name, start_s in skills:
            ns = EPOCH_NS + int(round(start_s * 1e9))
            msgs.append((ns, cs, serialize(T["std_msgs/msg/String"](data=name), "std_msgs/msg/String")))
        for ns, conn, raw in sorted(msgs, key=lambda m: m[0]):
            writer.write(conn, ns, raw)
    return path
