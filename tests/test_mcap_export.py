"""`auv-mujoco export RUN_DIR --mcap PATH`: the MCAP file read back with the mcap reader and mcap-ros2-support's
decoder, every channel checked against trajectory.npz read here, with the frame conversion written out here.

One 2 s run (paper_acoustic with its wrench parts recorded and two scheduled link changes, every 10th control
step kept) is made and exported once per module.
"""

from __future__ import annotations

import json
import math
import shutil
from collections import defaultdict
from pathlib import Path

import mcap.reader as mcap_reader  # the ros extra is part of the test extra: missing, these tests fail
import mcap_ros2.decoder as mcap_ros2_decoder
import numpy as np
import pytest

from auv_mujoco.apps.cli import main

ROOT = Path(__file__).resolve().parents[1]
TOL = 1e-9
"""Poses, twists and wrenches are float64 copies of float64 arithmetic (a sign, a swap, one sin and cos, one 2x2
rotation): they agree with the values computed here to a few ulp; 1e-9 leaves room and catches any wrong sign,
axis or angle."""

PARTS = ("thrust", "disturbance", "damping", "added_coriolis", "added_mass", "current")


def _scenario_text() -> str:
    text = (ROOT / "scenarios" / "paper_acoustic.toml").read_text()
    assert "[logging]\nevery = 1" in text
    text = text.replace("[logging]\nevery = 1", '[logging]\nforces = "on"\nevery = 10')
    return text + ('\n[[network.events]]\nt_s = 0.5\nkind = "link_down"\nedge = "F1 <- L1"\n'
                   '\n[[network.events]]\nt_s = 1.25\nkind = "link_up"\nedge = "F1 <- L1"\n')


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """(run directory, its MCAP file, the messages by topic: a list of (schema name, log_time, publish_time,
    decoded message, raw bytes))."""
    base = tmp_path_factory.mktemp("mcap")
    toml = base / "acoustic_events.toml"
    toml.write_text(_scenario_text())
    run_dir, out = base / "run", base / "run.mcap"
    assert main(["run", str(toml), "--duration", "2", "--no-rrd", "--out", str(run_dir), "--quiet"]) == 0
    assert main(["export", str(run_dir), "--mcap", str(out), "--quiet"]) == 0
    return run_dir, out, _read(out)


def _read(path: Path) -> dict[str, list]:
    by_topic: dict[str, list] = defaultdict(list)
    with open(path, "rb") as f:
        reader = mcap_reader.make_reader(f, decoder_factories=[mcap_ros2_decoder.DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            assert channel.message_encoding == "cdr" and schema.encoding == "ros2msg"
            by_topic[channel.topic].append((schema.name, message.log_time, message.publish_time, decoded,
                                            message.data))
    return by_topic


def _npz(run_dir: Path) -> dict[str, np.ndarray]:
    with np.load(run_dir / "trajectory.npz") as z:
        return {k: z[k] for k in z.files}


# --- the frame conversion, written out here (ENU map, FLU body; the testbed is x north, y east, psi from north
# towards east, body forward-starboard-down)
def _enu_position(eta):
    return np.stack([eta[..., 1], eta[..., 0], np.zeros(eta.shape[:-1])], axis=-1)


def _enu_quaternion(psi):
    yaw = np.pi / 2 - psi  # heading from east towards north
    zero = np.zeros_like(psi)
    return np.stack([zero, zero, np.sin(yaw / 2), np.cos(yaw / 2)], axis=-1)


def _flu(v):
    """[forward, starboard, about down] -> linear (forward, left, up), angular about (x, y, up)."""
    zero = np.zeros(v.shape[:-1])
    return np.stack([v[..., 0], -v[..., 1], zero], axis=-1), np.stack([zero, zero, -v[..., 2]], axis=-1)


def _xyz(vs):
    return np.array([[v.x, v.y, v.z] for v in vs])


def _xyzw(qs):
    return np.array([[q.x, q.y, q.z, q.w] for q in qs])


def _stamp_ns(header_or_stamp):
    s = getattr(header_or_stamp, "stamp", header_or_stamp)
    return s.sec * 1_000_000_000 + s.nanosec


def test_the_frame_conversion_of_a_hand_computed_pose():
    """eta = (3 m north, 4 m east, psi = 30 deg from north towards east), nu = (2, 1, 0.1), tau = (10, 5, 2):
    by hand, ENU position (4, 3, 0); yaw from east = 90 - 30 = 60 deg, q = (0, 0, sin 30, cos 30) =
    (0, 0, 0.5, 0.8660254...); the forward axis (1, 0, 0) turned by q points (cos 60, sin 60) = (0.5, 0.866):
    30 deg east of north; twist (2, -1, 0 | 0, 0, -0.1); wrench (10, -5, 0 | 0, 0, -2)."""
    from auv_mujoco.sinks.ros_frames import body_to_flu, position_enu, quaternion_enu

    eta = np.array([3.0, 4.0, math.pi / 6])
    assert np.allclose(position_enu(eta), [4.0, 3.0, 0.0], atol=1e-15)
    q = quaternion_enu(np.array(eta[2]))
    assert np.allclose(q, [0.0, 0.0, 0.5, math.sqrt(3) / 2], atol=1e-15)
    x, y, z, w = q
    forward = np.array([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)])  # R(q) e_x
    assert np.allclose(forward, [math.sin(math.pi / 6), math.cos(math.pi / 6), 0.0], atol=1e-15)
    left = np.array([2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)])  # R(q) e_y: port
    assert np.allclose(left, [-math.cos(math.pi / 6), math.sin(math.pi / 6), 0.0], atol=1e-15)  # 60 deg W of N
    assert np.allclose(body_to_flu(np.array([2.0, 1.0, 0.1])), [2.0, -1.0, 0.0, 0.0, 0.0, -0.1], atol=1e-15)
    assert np.allclose(body_to_flu(np.array([10.0, 5.0, 2.0])), [10.0, -5.0, 0.0, 0.0, 0.0, -2.0], atol=1e-15)


def test_topics_schemas_counts_and_stamps(exported):
    run_dir, _, by_topic = exported
    a = _npz(run_dir)
    k = len(a["t_s"])
    followers, leaders = [str(n) for n in a["follower_names"]], [str(n) for n in a["leader_names"]]
    expected = {MARKERS: "visualization_msgs/msg/MarkerArray", "/rosout": "rcl_interfaces/msg/Log",
                "/tf": "tf2_msgs/msg/TFMessage"}
    for name in followers + leaders:
        expected[f"/fleet/{name}/pose"] = "geometry_msgs/msg/PoseStamped"
        expected[f"/fleet/{name}/odom"] = "nav_msgs/msg/Odometry"
    for name in followers:
        expected[f"/fleet/{name}/wrench"] = "geometry_msgs/msg/WrenchStamped"
        for part in PARTS:
            expected[f"/fleet/{name}/wrench/{part}"] = "geometry_msgs/msg/WrenchStamped"
    assert set(by_topic) == set(expected)
    want_ns = np.rint(a["t_s"] * 1e9).astype(np.int64)
    for topic, msgs in by_topic.items():
        assert {m[0] for m in msgs} == {expected[topic]}, topic
        log_ns = np.array([m[1] for m in msgs])
        assert np.all(np.diff(log_ns) >= 0), f"{topic}: log times not monotonic"
        assert [m[2] for m in msgs] == list(log_ns), f"{topic}: publish time != log time"
        if topic == "/rosout":
            continue
        assert len(msgs) == k, f"{topic}: {len(msgs)} messages for {k} samples"
        assert np.array_equal(log_ns, want_ns), topic
        first = {MARKERS: lambda m: m.markers[0], "/tf": lambda m: m.transforms[0]}.get(topic, lambda m: m)
        stamps = [_stamp_ns(first(m[3]).header) for m in msgs]
        assert np.array_equal(stamps, want_ns), f"{topic}: header stamps"


MARKERS = "/fleet/markers"


def test_poses_and_odometry_match_the_trajectory(exported):
    run_dir, _, by_topic = exported
    a = _npz(run_dir)
    vehicles = [(str(n), a["eta"][:, j], a["nu"][:, j]) for j, n in enumerate(a["follower_names"])]
    for j, n in enumerate(a["leader_names"]):
        le, led = a["leaders_eta"][:, j], a["leaders_eta_dot"][:, j]
        c, s = np.cos(le[:, 2]), np.sin(le[:, 2])
        nu_leader = np.stack([c * led[:, 0] + s * led[:, 1], -s * led[:, 0] + c * led[:, 1], led[:, 2]], axis=1)
        vehicles.append((str(n), le, nu_leader))
    for name, eta, nu in vehicles:
        pos, quat = _enu_position(eta), _enu_quaternion(eta[:, 2])
        poses = [m[3] for m in by_topic[f"/fleet/{name}/pose"]]
        assert {p.header.frame_id for p in poses} == {"map"}
        np.testing.assert_allclose(_xyz([p.pose.position for p in poses]), pos, rtol=0, atol=TOL)
        np.testing.assert_allclose(_xyzw([p.pose.orientation for p in poses]), quat, rtol=0, atol=TOL)
        odom = [m[3] for m in by_topic[f"/fleet/{name}/odom"]]
        assert {(o.header.frame_id, o.child_frame_id) for o in odom} == {("map", f"{name}/base_link")}
        np.testing.assert_allclose(_xyz([o.pose.pose.position for o in odom]), pos, rtol=0, atol=TOL)
        np.testing.assert_allclose(_xyzw([o.pose.pose.orientation for o in odom]), quat, rtol=0, atol=TOL)
        lin, ang = _flu(nu)
        np.testing.assert_allclose(_xyz([o.twist.twist.linear for o in odom]), lin, rtol=0, atol=TOL)
        np.testing.assert_allclose(_xyz([o.twist.twist.angular for o in odom]), ang, rtol=0, atol=TOL)
        assert all(not any(o.pose.covariance) and not any(o.twist.covariance) for o in odom)
        assert all(len(o.pose.covariance) == 36 == len(o.twist.covariance) for o in odom)


def test_tf_places_every_body_frame_at_its_pose(exported):
    run_dir, _, by_topic = exported
    a = _npz(run_dir)
    names = [str(n) for n in a["follower_names"]] + [str(n) for n in a["leader_names"]]
    eta = np.concatenate((a["eta"], a["leaders_eta"]), axis=1)
    msgs = [m[3] for m in by_topic["/tf"]]
    for i, msg in enumerate(msgs):
        assert [t.child_frame_id for t in msg.transforms] == [f"{n}/base_link" for n in names]
        assert {t.header.frame_id for t in msg.transforms} == {"map"}
        assert {_stamp_ns(t.header) for t in msg.transforms} == {round(float(a["t_s"][i]) * 1e9)}
    translation = np.array([_xyz([t.transform.translation for t in m.transforms]) for m in msgs])
    rotation = np.array([_xyzw([t.transform.rotation for t in m.transforms]) for m in msgs])
    np.testing.assert_allclose(translation, _enu_position(eta), rtol=0, atol=TOL)
    np.testing.assert_allclose(rotation, _enu_quaternion(eta[..., 2]), rtol=0, atol=TOL)


def test_wrenches_match_tau_and_the_recorded_parts(exported):
    run_dir, _, by_topic = exported
    a = _npz(run_dir)
    for j, name in enumerate(str(n) for n in a["follower_names"]):
        for suffix, source in [("wrench", a["tau"])] + [(f"wrench/{p}", a[f"force_{p}"]) for p in PARTS]:
            msgs = [m[3] for m in by_topic[f"/fleet/{name}/{suffix}"]]
            assert {w.header.frame_id for w in msgs} == {f"{name}/base_link"}
            force, torque = _flu(source[:, j])
            np.testing.assert_allclose(_xyz([w.wrench.force for w in msgs]), force, rtol=0, atol=TOL)
            np.testing.assert_allclose(_xyz([w.wrench.torque for w in msgs]), torque, rtol=0, atol=TOL)
    # the disturbance's part is the force on the vehicle, -tau_w (eq. 3): the recorded arrays say so too
    assert np.array_equal(a["force_disturbance"], -a["tau_w"])


def _shoelace(xy):
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * float(np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]))


def test_markers_show_the_leaders_the_hull_and_the_followers(exported):
    run_dir, _, by_topic = exported
    a = _npz(run_dir)
    msgs = [m[3] for m in by_topic[MARKERS]]
    inside = a["hull_distance_m"] <= 1e-6
    for i in (0, len(msgs) // 2, len(msgs) - 1):
        by_ns = {mk.ns: mk for mk in msgs[i].markers}
        assert set(by_ns) == {"leaders", "hull", "hull_area", "followers"}
        assert {mk.header.frame_id for mk in by_ns.values()} == {"map"}
        assert (by_ns["leaders"].type, by_ns["hull"].type, by_ns["hull_area"].type, by_ns["followers"].type) == (
            7, 4, 11, 7)  # SPHERE_LIST, LINE_STRIP, TRIANGLE_LIST, SPHERE_LIST
        leaders = _enu_position(a["leaders_eta"][i])
        np.testing.assert_allclose(_xyz(by_ns["leaders"].points), leaders, rtol=0, atol=TOL)
        np.testing.assert_allclose(_xyz(by_ns["followers"].points), _enu_position(a["eta"][i]), rtol=0, atol=TOL)
        colors = np.array([[c.r, c.g, c.b, c.a] for c in by_ns["followers"].colors])
        assert len(colors) == len(inside[i])
        # two colours, one per membership (inside the hull or not)
        for flag in (True, False):
            assert len({tuple(c) for c in colors[inside[i] == flag]}) <= 1
        if inside[i].any() and (~inside[i]).any():
            assert not np.array_equal(colors[inside[i]][0], colors[~inside[i]][0])
        # three leaders: the hull is their triangle, closed, counter-clockwise seen from up (ENU)
        ring = _xyz(by_ns["hull"].points)
        assert len(ring) == 4 and np.allclose(ring[0], ring[-1], atol=0)
        assert sorted(map(tuple, ring[:3])) == sorted(map(tuple, leaders))
        area = _shoelace(ring[:, :2])
        assert area > 0
        tri = _xyz(by_ns["hull_area"].points).reshape(-1, 3, 3)
        u, v = tri[:, 1, :2] - tri[:, 0, :2], tri[:, 2, :2] - tri[:, 0, :2]
        fan_area = 0.5 * float(np.sum(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]))
        assert fan_area == pytest.approx(area, rel=1e-12)


def test_events_are_the_runs_events(exported):
    run_dir, _, by_topic = exported
    metrics = json.loads((run_dir / "metrics.json").read_text())
    logs = [m[3] for m in by_topic["/rosout"]]
    got = [(_stamp_ns(lg), lg.level, lg.msg) for lg in logs]
    assert {lg.name for lg in logs} == {"auv_mujoco"}
    assert all(ns == m[1] for (ns, _, _), m in zip(got, by_topic["/rosout"]))
    network = [(round(ev["t_s"] * 1e9), 30 if ev["what"].endswith(" down") else 20, f"network: {ev['what']}")
               for ev in metrics["network"]["events"]]
    assert len(network) >= 2  # the two scheduled link changes at least
    assert {w for _, _, w in network} >= {"network: link F1 <- L1 down", "network: link F1 <- L1 up"}
    for ev in network:
        assert ev in got
    t_end_ns = round(float(_npz(run_dir)["t_s"][-1]) * 1e9)
    assert got[-1][0] == t_end_ns and got[-1][1] == 20
    assert got[-1][2].startswith(f"run end: status {metrics['status']}, {metrics['steps']} control steps")


def test_a_runs_interruption_is_a_warning_at_its_end(exported, tmp_path):
    run_dir, _, _ = exported
    copy = tmp_path / "run"
    shutil.copytree(run_dir, copy)
    metrics = json.loads((copy / "metrics.json").read_text())
    metrics.update(status="interrupted", error="interrupted by SIGTERM at t = 1.990 s")
    (copy / "metrics.json").write_text(json.dumps(metrics))
    out = tmp_path / "i.mcap"
    assert main(["export", str(copy), "--mcap", str(out), "--every", "50", "--quiet"]) == 0
    logs = [(m[3].level, m[3].msg) for m in _read(out)["/rosout"]]
    assert (30, "interrupted: interrupted by SIGTERM at t = 1.990 s") in logs
    assert logs[-1][1].startswith("run end: status interrupted")


def test_every_keeps_one_sample_in_n(exported, tmp_path):
    run_dir, _, _ = exported
    a = _npz(run_dir)
    out = tmp_path / "e.mcap"
    assert main(["export", str(run_dir), "--mcap", str(out), "--every", "7", "--quiet"]) == 0
    poses = _read(out)["/fleet/F2/pose"]
    want = a["eta"][::7, 1]
    assert len(poses) == len(want)
    np.testing.assert_allclose(_xyz([m[3].pose.position for m in poses]), _enu_position(want), rtol=0, atol=TOL)
    assert [m[1] for m in poses] == list(np.rint(a["t_s"][::7] * 1e9).astype(np.int64))


def test_the_encoding_is_byte_for_byte_mcap_ros2_supports(exported):
    """The numpy encoder against the library's reference encoder, which follows the stored schema text."""
    from mcap_ros2._dynamic import serialize_dynamic

    _, out, by_topic = exported
    with open(out, "rb") as f:
        schemas = {s.name: s.data.decode() for s in mcap_reader.make_reader(f).get_summary().schemas.values()}
    seen = set()
    for topic, msgs in sorted(by_topic.items()):
        name = msgs[0][0]
        if name in seen and topic != "/rosout":
            continue
        seen.add(name)
        encode = serialize_dynamic(name, schemas[name])[name]
        for m in (msgs[0], msgs[-1]):
            assert encode(m[3]) == m[4], f"{topic}: the bytes differ from mcap-ros2-support's encoding"
    assert len(seen) == 6


def _fails(capsys, argv, *needles):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    for needle in needles:
        assert str(needle) in err, err
    return err


def test_bad_input_is_one_line_naming_the_path(exported, tmp_path, capsys):
    run_dir, _, _ = exported
    out = tmp_path / "x.mcap"
    _fails(capsys, ["export", str(tmp_path / "nowhere"), "--mcap", str(out)], tmp_path / "nowhere", "no such folder")
    empty = tmp_path / "empty"
    empty.mkdir()
    _fails(capsys, ["export", str(empty), "--mcap", str(out)], empty, "no trajectory.npz")
    (empty / "comparison.json").write_text("{}")
    _fails(capsys, ["export", str(empty), "--mcap", str(out)], empty, "a compare folder")
    broken = tmp_path / "broken"
    shutil.copytree(run_dir, broken)
    (broken / "trajectory.npz").write_bytes(b"not a zip")
    _fails(capsys, ["export", str(broken), "--mcap", str(out)], broken / "trajectory.npz", "cannot be read")
    _fails(capsys, ["export", str(run_dir), "--mcap", str(tmp_path)], tmp_path, "is a folder")
    _fails(capsys, ["export", str(run_dir), "--mcap", str(tmp_path / "no" / "x.mcap")], tmp_path / "no",
           "does not exist")
    _fails(capsys, ["export", str(run_dir), "--mcap", "/proc/self/x.mcap"], "/proc/self/", "cannot write")
    _fails(capsys, ["export", str(run_dir), "--mcap", str(out), "--every", "0"], "--every 0")
    _fails(capsys, ["export", str(run_dir)], "--mcap PATH")
    assert not out.exists() and not list(tmp_path.glob(".x.mcap*"))


def test_an_existing_file_is_kept_unless_overwrite(exported, tmp_path, capsys):
    run_dir, _, _ = exported
    out = tmp_path / "x.mcap"
    out.write_bytes(b"earlier")
    _fails(capsys, ["export", str(run_dir), "--mcap", str(out)], out, "--overwrite")
    assert out.read_bytes() == b"earlier"
    assert main(["export", str(run_dir), "--mcap", str(out), "--every", "100", "--overwrite", "--quiet"]) == 0
    assert out.read_bytes()[:8] == b"\x89MCAP0\r\n"


def test_an_interrupted_export_leaves_no_file(exported, tmp_path, monkeypatch, capsys):
    """Ctrl-C in the middle (here: while the second block is encoded): no file under PATH, no temporary left,
    an earlier file untouched."""
    from auv_mujoco.sinks import mcap_export

    run_dir, _, _ = exported
    out = tmp_path / "x.mcap"
    out.write_bytes(b"earlier")
    real, calls = mcap_export.batch, []

    def batch(*args, **kwargs):
        calls.append(1)
        if len(calls) > 60:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(mcap_export, "batch", batch)
    monkeypatch.setattr(mcap_export, "MESSAGES_PER_BLOCK", 53 * 50)  # 53 channels: blocks of 50 samples
    assert main(["export", str(run_dir), "--mcap", str(out), "--overwrite", "--quiet"]) == 130
    assert out.read_bytes() == b"earlier"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.mcap"]


def test_without_the_extra_it_says_what_to_install(exported, tmp_path, monkeypatch, capsys):
    import sys

    run_dir, _, _ = exported
    monkeypatch.setitem(sys.modules, "mcap", None)  # import mcap raises ImportError
    _fails(capsys, ["export", str(run_dir), "--mcap", str(tmp_path / "x.mcap")], "pip install 'auv-mujoco[ros]'")


def test_the_schemas_name_every_dependency_once():
    from auv_mujoco.sinks.ros2_schemas import schema_text

    text = schema_text("nav_msgs/Odometry")
    sections = text.split("=" * 80 + "\n")
    heads = [s.splitlines()[0] for s in sections[1:]]
    assert heads == ["MSG: std_msgs/Header", "MSG: builtin_interfaces/Time", "MSG: geometry_msgs/PoseWithCovariance",
                     "MSG: geometry_msgs/Pose", "MSG: geometry_msgs/Point", "MSG: geometry_msgs/Quaternion",
                     "MSG: geometry_msgs/TwistWithCovariance", "MSG: geometry_msgs/Twist",
                     "MSG: geometry_msgs/Vector3"]


def test_a_long_export_reports_its_progress(exported, tmp_path, monkeypatch, capsys):
    """Progress after each block of samples (here 4 blocks of 50 of the 200 samples), on stderr; the summary line
    on stdout names the file, the messages and the samples."""
    from auv_mujoco.sinks import mcap_export

    run_dir, _, by_topic = exported
    monkeypatch.setattr(mcap_export, "MESSAGES_PER_BLOCK", 53 * 50)  # 53 channels: blocks of 50 samples
    out = tmp_path / "p.mcap"
    assert main(["export", str(run_dir), "--mcap", str(out)]) == 0
    captured = capsys.readouterr()
    lines = [ln for ln in captured.err.splitlines() if ln.startswith("export [")]
    assert [ln.split("]")[1].split()[0] for ln in lines] == ["50/200", "100/200", "150/200", "200/200"]
    n_messages = sum(len(v) for v in by_topic.values())
    assert captured.out.strip().startswith(f"wrote {out}: {n_messages} messages on {len(by_topic)} topics, 200 samples")


def test_sigterm_during_an_export_leaves_no_file(exported, tmp_path, monkeypatch):
    """SIGTERM (a CI job cancelled, `kill`) mid-export is Ctrl-C: exit 130, no temporary left, an earlier file
    untouched. The signal is sent to this process from the progress callback after the first block."""
    import os
    import signal

    from auv_mujoco.apps import export
    from auv_mujoco.sinks import mcap_export

    run_dir, _, _ = exported
    out = tmp_path / "x.mcap"
    out.write_bytes(b"earlier")
    monkeypatch.setattr(mcap_export, "MESSAGES_PER_BLOCK", 53 * 50)  # 53 channels: blocks of 50 samples
    monkeypatch.setattr(export._SampleProgress, "__call__", lambda self, done, total, wall_s: os.kill(
        os.getpid(), signal.SIGTERM))
    before = signal.getsignal(signal.SIGTERM)
    assert main(["export", str(run_dir), "--mcap", str(out), "--overwrite"]) == 130
    assert out.read_bytes() == b"earlier"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.mcap"]
    assert signal.getsignal(signal.SIGTERM) is before  # the handler is restored
