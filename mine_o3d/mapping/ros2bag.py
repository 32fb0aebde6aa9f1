"""A scene as a ROS 2 bag in MCAP storage (``python -m mine_o3d.export rosbag``), written with ``rosbags``
(pure Python, Apache-2.0; no ROS installation), messages of the ROS 2 Humble type definitions.

Frames (REP 103/105): ``map`` (the world frame, +z up, metres) → ``base_link`` (at the camera, x forward,
y left, z up; on /tf at every frame) → ``camera`` (the OpenCV optical frame, x right, y down, z forward),
``lidar`` (x forward, y left, z up) and ``imu`` (camera_from_imu), all three on /tf_static. Stamps are the
walk's time plus :data:`EPOCH_NS`; every message's log time is its header stamp. Topics: :data:`TOPICS`
and the IMU's (imu.json → rostopic, and ``<rostopic>/clean``); docs/dataset-format.md says what each holds.
"""

from __future__ import annotations

from pathlib import Path
from types import MappingProxyType

import numpy as np

from ..core.errors import OutputError
from ..core.geometry import quat_from_matrix, readonly
from ..dataset.reader import read_png

EPOCH_NS = 1_700_000_000 * 10**9  # stamp of walk time 0: 2023-11-14 22:13:20 UTC
# base_from_camera: camera x (right) = base −y, camera y (down) = base −z, camera z (forward) = base x
BASE_FROM_CAMERA = readonly([[0.0, 0.0, 1.0, 0.0], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.0],
                             [0.0, 0.0, 0.0, 1.0]])
TOPICS = MappingProxyType({  # topic: message type
    "/tf": "tf2_msgs/msg/TFMessage", "/tf_static": "tf2_msgs/msg/TFMessage",
    "/ground_truth/camera_pose": "geometry_msgs/msg/PoseStamped",
    "/camera/color/image_raw": "sensor_msgs/msg/Image", "/camera/color/camera_info": "sensor_msgs/msg/CameraInfo",
    "/camera/depth/image_raw": "sensor_msgs/msg/Image", "/camera/depth/camera_info": "sensor_msgs/msg/CameraInfo",
    "/camera/instances/image_raw": "sensor_msgs/msg/Image", "/camera/classes/image_raw": "sensor_msgs/msg/Image",
    "/lidar/points": "sensor_msgs/msg/PointCloud2",
})
# PointCloud2 layout: the Velodyne driver's XYZIRT (x y z intensity float32, ring uint16, time float32, packed),
# then the labels
CLOUD_FIELDS = (("x", 0, "FLOAT32"), ("y", 4, "FLOAT32"), ("z", 8, "FLOAT32"), ("intensity", 12, "FLOAT32"),
                ("ring", 16, "UINT16"), ("time", 18, "FLOAT32"), ("instance", 22, "UINT16"), ("class_id", 24, "UINT8"))
CLOUD_DTYPE = np.dtype({"names": [f[0] for f in CLOUD_FIELDS], "offsets": [f[1] for f in CLOUD_FIELDS],
                        "formats": ["<f4", "<f4", "<f4", "<f4", "<u2", "<f4", "<u2", "u1"], "itemsize": 25})


def stamp_ns(t: float) -> int:
    """Walk time ``t`` (s) → nanoseconds on the bag's clock."""
    return EPOCH_NS + int(round(float(t) * 1e9))


class _Msgs:
    """Builds the messages from the typestore's classes."""

    def __init__(self):
        from rosbags.typesys import Stores, get_typestore

        self.ts = get_typestore(Stores.ROS2_HUMBLE)
        self.t = self.ts.types

    def header(self, ns: int, frame: str):
        return self.t["std_msgs/msg/Header"](stamp=self.t["builtin_interfaces/msg/Time"](
            sec=ns // 10**9, nanosec=ns % 10**9), frame_id=frame)

    def vec(self, name: str, v):
        return self.t[f"geometry_msgs/msg/{name}"](x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def quat(self, r):
        q = quat_from_matrix(r)
        return self.t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])

    def transform(self, ns: int, parent: str, child: str, m: np.ndarray):
        g = self.t
        tf = g["geometry_msgs/msg/Transform"](translation=self.vec("Vector3", m[:3, 3]), rotation=self.quat(m[:3, :3]))
        return g["geometry_msgs/msg/TransformStamped"](header=self.header(ns, parent), child_frame_id=child,
                                                       transform=tf)

    def tfs(self, transforms):
        return self.t["tf2_msgs/msg/TFMessage"](transforms=transforms)

    def pose(self, ns: int, m: np.ndarray):
        g = self.t
        p = g["geometry_msgs/msg/Pose"](position=self.vec("Point", m[:3, 3]), orientation=self.quat(m[:3, :3]))
        return g["geometry_msgs/msg/PoseStamped"](header=self.header(ns, "map"), pose=p)

    def image(self, ns: int, img: np.ndarray, encoding: str):
        img = np.ascontiguousarray(img)
        h, w = img.shape[:2]
        return self.t["sensor_msgs/msg/Image"](header=self.header(ns, "camera"), height=h, width=w, encoding=encoding,
                                               is_bigendian=0, step=img.nbytes // h,
                                               data=img.reshape(-1).view(np.uint8))

    def camera_info(self, ns: int, w: int, h: int, k: np.ndarray, d):
        g = self.t
        p = np.hstack([k, np.zeros((3, 1))])
        roi = g["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        return g["sensor_msgs/msg/CameraInfo"](header=self.header(ns, "camera"), height=h, width=w,
                                               distortion_model="plumb_bob", d=np.asarray(d, dtype=np.float64),
                                               k=k.reshape(-1).astype(np.float64), r=np.eye(3).reshape(-1),
                                               p=p.reshape(-1), binning_x=0, binning_y=0, roi=roi)

    def cloud(self, ns: int, rows: np.ndarray):
        g = self.t
        pf = g["sensor_msgs/msg/PointField"]
        fields = [pf(name=n, offset=o, datatype=getattr(pf, kind), count=1) for n, o, kind in CLOUD_FIELDS]
        return g["sensor_msgs/msg/PointCloud2"](header=self.header(ns, "lidar"), height=1, width=len(rows),
                                                fields=fields, is_bigendian=False, point_step=CLOUD_DTYPE.itemsize,
                                                row_step=CLOUD_DTYPE.itemsize * len(rows),
                                                data=np.frombuffer(rows.tobytes(), np.uint8), is_dense=True)

    def imu(self, ns: int, accel, gyro, var_a: float, var_g: float):
        g = self.t
        no_orientation = np.zeros(9)
        no_orientation[0] = -1.0  # sensor_msgs/Imu: no orientation estimate
        return g["sensor_msgs/msg/Imu"](
            header=self.header(ns, "imu"), orientation=g["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            orientation_covariance=no_orientation, angular_velocity=self.vec("Vector3", gyro),
            angular_velocity_covariance=np.diag([var_g] * 3).reshape(-1),
            linear_acceleration=self.vec("Vector3", accel),
            linear_acceleration_covariance=np.diag([var_a] * 3).reshape(-1))


def cloud_rows(scan: np.ndarray) -> np.ndarray:
    """A scan's PLY vertices (mine_o3d.mapping.scene_files.read_ply) in :data:`CLOUD_DTYPE`: intensity 0 and
    time 0 where the scan has none."""
    rows = np.zeros(len(scan), CLOUD_DTYPE)
    for name in ("x", "y", "z", "intensity", "ring", "time", "instance"):
        if name in scan.dtype.names:
            rows[name] = scan[name]
    rows["class_id"] = scan["class_id"]
    return rows


def camera_infos(scene) -> tuple[tuple, tuple]:
    """(width, height, K, D) of the RGB image and of the depth grid, in OpenCV's integer-centre convention."""
    cam = scene.camera
    d = list(cam.get("distortion") or [0.0] * 5)
    grid = np.array(cam["grid"]["K"], dtype=np.float64)
    grid[:2, 2] -= 0.5
    return ((cam["width"], cam["height"], np.array(cam["opencv"]["K"], dtype=np.float64), d),
            (cam["grid"]["cols"], cam["grid"]["rows"], grid, d))


def _frame_messages(scene, m: _Msgs, f: int):
    """(topic, message) of frame ``f``: tf, ground truth, camera infos and the images the walk wrote."""
    ns, pose = stamp_ns(scene.times[f]), scene.poses[f]
    out = [("/tf", m.tfs([m.transform(ns, "map", "base_link", pose @ BASE_FROM_CAMERA.T)])),  # world_from_base
           ("/ground_truth/camera_pose", m.pose(ns, pose))]
    colour, grid = camera_infos(scene)
    rgb = scene.frame_file("rgb", f)
    if rgb is not None:
        out += [("/camera/color/camera_info", m.camera_info(ns, *colour)),
                ("/camera/color/image_raw", m.image(ns, read_png(rgb)[..., ::-1], "rgb8"))]
    depth = scene.frame_file("depth", f)
    if depth is not None:
        metres = read_png(depth).astype(np.float32) / np.float32(scene.camera["depth_scale"])
        metres[metres == 0] = np.nan  # REP 118: no return
        out += [("/camera/depth/camera_info", m.camera_info(ns, *grid)),
                ("/camera/depth/image_raw", m.image(ns, metres, "32FC1"))]
    for folder, topic, enc in (("labels", "/camera/instances/image_raw", "16UC1"),
                               ("classes", "/camera/classes/image_raw", "mono8")):
        p = scene.frame_file(folder, f)
        if p is not None:
            out.append((topic, m.image(ns, read_png(p), enc)))
    return out


def _events(scene, imu_rows) -> list[tuple[int, int, str, int]]:
    """(stamp, order, kind, index) of every message group, in time order."""
    ev = [(stamp_ns(t), 1, "frame", f) for f, t in enumerate(scene.times)]
    ev += [(stamp_ns(t), 2, "scan", i) for i, t in enumerate(scene.scan_times)]
    if imu_rows is not None:
        ev += [(stamp_ns(t), 3, "imu", k) for k, t in enumerate(imu_rows[:, 0])]
    return sorted(ev)


def static_transforms(scene) -> list[tuple[str, np.ndarray]]:
    """(child frame, base_from_child) on /tf_static."""
    out = [("camera", np.array(BASE_FROM_CAMERA))]
    if scene.lidar is not None:
        out.append(("lidar", BASE_FROM_CAMERA @ np.array(scene.lidar["camera_from_lidar"], dtype=np.float64)))
    if scene.imu is not None:
        out.append(("imu", BASE_FROM_CAMERA @ np.array(scene.imu["camera_from_imu"], dtype=np.float64)))
    return out


def latched_qos():
    """/tf_static's QoS as tf2 offers it: reliable, transient local, keep last 1 (a player re-offers it to late
    subscribers)."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    never = QosTime(9223372036, 854775807)  # rmw's "infinite"
    return Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, never, never,
               QosLiveliness.AUTOMATIC, never, False)


def write_bag(scene, path: Path) -> dict[str, int]:
    """Scene ``scene`` (mine_o3d.mapping.scene_files.ExportScene) as a ROS 2 bag at ``path`` (a new folder);
    returns the messages written per topic."""
    try:
        from rosbags.rosbag2 import StoragePlugin, Writer
    except ImportError:
        raise OutputError("the rosbag export needs rosbags: pip install 'mine_o3d[export]' (or pip install "
                          "rosbags)") from None
    m = _Msgs()
    imu_topic = scene.imu["rostopic"] if scene.imu is not None else None
    counts: dict[str, int] = {}
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {}

        def put(topic: str, msg, ns: int) -> None:
            if topic not in conns:
                qos = (latched_qos(),) if topic == "/tf_static" else ()
                conns[topic] = w.add_connection(topic, msg.__msgtype__, typestore=m.ts, offered_qos_profiles=qos)
            w.write(conns[topic], ns, m.ts.serialize_cdr(msg, msg.__msgtype__))
            counts[topic] = counts.get(topic, 0) + 1

        ns0 = stamp_ns(scene.times[0])
        put("/tf_static", m.tfs([m.transform(ns0, "base_link", c, t) for c, t in static_transforms(scene)]), ns0)
        imu = _imu_source(scene)
        for ns, _, kind, i in _events(scene, imu[0]):
            if kind == "frame":
                for topic, msg in _frame_messages(scene, m, i):
                    put(topic, msg, ns)
            elif kind == "scan":
                put("/lidar/points", m.cloud(ns, cloud_rows(scene.scan(scene.scan_frames[i]))), ns)
            else:
                row, var_a, var_g = imu[0][i], imu[1], imu[2]
                put(imu_topic, m.imu(ns, row[7:10], row[10:13], var_a, var_g), ns)
                put(f"{imu_topic}/clean", m.imu(ns, row[1:4], row[4:7], 0.0, 0.0), ns)
    return counts


def _imu_source(scene):
    """(imu.csv rows, accelerometer and gyroscope white-noise variances per sample) or (None, 0, 0)."""
    if scene.imu is None:
        return None, 0.0, 0.0
    names, rows = scene.imu_samples()
    if names[:13] != list(scene.imu["columns"])[:13]:
        raise OutputError(f"{scene.root / 'imu.csv'}: its columns are not imu.json's; re-run the walk")
    n, rate = scene.imu["noise"], float(scene.imu["rate_hz"])
    return rows, n["accelerometer_noise_density"] ** 2 * rate, n["gyroscope_noise_density"] ** 2 * rate
