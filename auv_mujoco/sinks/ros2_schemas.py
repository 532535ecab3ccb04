"""The ROS 2 message definitions an MCAP export names (:mod:`auv_mujoco.sinks.mcap_export`), each written once.

The texts are the fields of the ROS 2 Jazzy interfaces (also those of Kilted and Rolling; comments dropped) in
the `.msg` language. An MCAP schema of encoding ``ros2msg`` is a message's definition followed by those of every
message it uses, each after a line of 80 ``=`` and a ``MSG: package/Type`` line (:func:`schema_text`): the form
``mcap-ros2-support``, Foxglove and rosbag2's MCAP storage plugin read. Humble's ``visualization_msgs/Marker`` has
fewer fields (no texture, uv_coordinates or mesh_file); a reader decodes by the schema stored in the file, so
Foxglove reads these files whatever ROS release it knows, but ``ros2 bag play`` on Humble cannot republish the
markers.
"""

from __future__ import annotations

__all__ = ["DEFINITIONS", "dependencies", "schema_name", "schema_text"]

DEFINITIONS: dict[str, str] = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "builtin_interfaces/Duration": "int32 sec\nuint32 nanosec\n",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "std_msgs/ColorRGBA": "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    "geometry_msgs/Pose": "Point position\nQuaternion orientation\n",
    "geometry_msgs/PoseStamped": "std_msgs/Header header\nPose pose\n",
    "geometry_msgs/PoseWithCovariance": "Pose pose\nfloat64[36] covariance\n",
    "geometry_msgs/Twist": "Vector3 linear\nVector3 angular\n",
    "geometry_msgs/TwistWithCovariance": "Twist twist\nfloat64[36] covariance\n",
    "geometry_msgs/Wrench": "Vector3 force\nVector3 torque\n",
    "geometry_msgs/WrenchStamped": "std_msgs/Header header\nWrench wrench\n",
    "geometry_msgs/Transform": "Vector3 translation\nQuaternion rotation\n",
    "geometry_msgs/TransformStamped": "std_msgs/Header header\nstring child_frame_id\nTransform transform\n",
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms\n",
    "nav_msgs/Odometry": ("std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n"
                          "geometry_msgs/TwistWithCovariance twist\n"),
    "sensor_msgs/CompressedImage": "std_msgs/Header header\nstring format\nuint8[] data\n",
    "visualization_msgs/UVCoordinate": "float32 u\nfloat32 v\n",
    "visualization_msgs/MeshFile": "string filename\nuint8[] data\n",
    "visualization_msgs/Marker": (
        "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\nint32 LINE_STRIP=4\nint32 LINE_LIST=5\n"
        "int32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\nint32 TEXT_VIEW_FACING=9\n"
        "int32 MESH_RESOURCE=10\nint32 TRIANGLE_LIST=11\nint32 ARROW_STRIP=12\n"
        "int32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\n"
        "std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\ngeometry_msgs/Pose pose\n"
        "geometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\nbuiltin_interfaces/Duration lifetime\n"
        "bool frame_locked\ngeometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] colors\nstring texture_resource\n"
        "sensor_msgs/CompressedImage texture\nUVCoordinate[] uv_coordinates\nstring text\nstring mesh_resource\n"
        "MeshFile mesh_file\nbool mesh_use_embedded_materials\n"),
    "visualization_msgs/MarkerArray": "Marker[] markers\n",
    "rcl_interfaces/Log": ("byte DEBUG=10\nbyte INFO=20\nbyte WARN=30\nbyte ERROR=40\nbyte FATAL=50\n"
                           "builtin_interfaces/Time stamp\nuint8 level\nstring name\nstring msg\nstring file\n"
                           "string function\nuint32 line\n"),
}
"""``package/Type`` -> its fields in the .msg language (a type of the same package is named without it)."""

_PRIMITIVES = frozenset({"bool", "byte", "char", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64",
                         "uint64", "float32", "float64", "string", "wstring"})

_SEPARATOR = "=" * 80


def schema_name(name: str) -> str:
    """The ROS 2 type name of ``package/Type``: ``package/msg/Type`` (what a channel's schema is called)."""
    pkg, _, typ = name.partition("/")
    return f"{pkg}/msg/{typ}"


def _field_types(name: str) -> list[str]:
    """The message types ``name``'s fields use, as ``package/Type``, in field order (constants skipped)."""
    pkg = name.partition("/")[0]
    out = []
    for line in DEFINITIONS[name].splitlines():
        words = line.split()
        if not words or "=" in words[1]:
            continue
        base = words[0].split("[", 1)[0]
        if base in _PRIMITIVES:
            continue
        out.append(base if "/" in base else f"{pkg}/{base}")
    return out


def dependencies(name: str) -> list[str]:
    """Every message ``name`` uses, directly or through another, each once, depth first in field order."""
    seen: list[str] = []

    def visit(n: str) -> None:
        for dep in _field_types(n):
            if dep not in seen:
                seen.append(dep)
                visit(dep)

    visit(name)
    return seen


def schema_text(name: str) -> str:
    """The concatenated definition of ``package/Type``: its own fields, then each dependency's."""
    parts = [DEFINITIONS[name]]
    for dep in dependencies(name):
        parts.append(f"{_SEPARATOR}\nMSG: {dep}\n{DEFINITIONS[dep]}")
    return "".join(parts)
