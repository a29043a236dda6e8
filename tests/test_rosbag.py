"""Runs other tools open (issue 30): the ROS 2 bag, trajectory.csv's units, the sweep's
columns.json.

The bag is read back with rosbags' own reader (not pvfc's writer code) and every message is
compared with the Result it came from, bit for bit: float64 survives CDR unchanged.
"""

from __future__ import annotations

import datetime as dt
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

import pvfc
from pvfc.cli import main

rosbags = pytest.importorskip("rosbags")  # in the [test] extra, so CI runs these

ROOT = Path(__file__).resolve().parents[1]
QUICK = {"simulation.mode": "sampled", "simulation.duration": 0.12, "output.plots": False,
         "output.animation": False}


@pytest.fixture(scope="module")
def bag_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bag") / "o"
    result = pvfc.run(None, {**QUICK, "output.rosbag": True}, out=out)
    return result, out


def _read(folder):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    msgs: dict[str, list] = {}
    with Reader(folder) as reader:
        kinds = {c.topic: c.msgtype for c in reader.connections}
        for conn, stamp, raw in reader.messages():
            msgs.setdefault(conn.topic, []).append((stamp, ts.deserialize_cdr(raw, conn.msgtype)))
        start = reader.start_time
    return kinds, msgs, start


def test_the_bag_round_trips_every_message_bit_exact(bag_run):
    result, out = bag_run
    assert "rosbag" in result.summary["outputs"]
    assert (out / "rosbag" / "metadata.yaml").is_file()
    assert [p.suffix for p in (out / "rosbag").glob("*.mcap")] == [".mcap"]
    kinds, msgs, _ = _read(out / "rosbag")
    assert kinds == {
        "/pvfc/joint_states": "sensor_msgs/msg/JointState",
        "/pvfc/joint_states/measured": "sensor_msgs/msg/JointState",
        "/pvfc/omega_d": "sensor_msgs/msg/JointState",
        "/pvfc/xi": "sensor_msgs/msg/JointState",
        "/pvfc/tip": "geometry_msgs/msg/PointStamped",
        "/pvfc/closest_point": "geometry_msgs/msg/PointStamped",
        "/pvfc/field_velocity": "geometry_msgs/msg/Vector3Stamped",
        "/pvfc/task_velocity": "geometry_msgs/msg/Vector3Stamped",
        "/pvfc/distance": "std_msgs/msg/Float64",
    }
    N = result.t.size
    assert N == 121 and all(len(v) == N for v in msgs.values())

    def stack(topic, get):
        return np.array([get(m) for _, m in msgs[topic]])

    def same(a, b):
        return np.array_equal(np.asarray(a, float), np.asarray(b, float), equal_nan=True)

    js = msgs["/pvfc/joint_states"]
    assert all(list(m.name) == list(result.joint_names) for _, m in js)
    assert all(m.header.frame_id == "world" for _, m in js)
    assert same(stack("/pvfc/joint_states", lambda m: m.position), result.q)
    assert same(stack("/pvfc/joint_states", lambda m: m.velocity), result.qd)
    assert same(stack("/pvfc/joint_states", lambda m: m.effort), result.tau)
    assert same(stack("/pvfc/joint_states/measured", lambda m: m.position), result.q_meas)
    assert same(stack("/pvfc/joint_states/measured", lambda m: m.effort), result.tau)
    assert all(m.velocity.size == 0 for _, m in msgs["/pvfc/joint_states/measured"])
    assert same(stack("/pvfc/omega_d", lambda m: m.velocity), result.omega_d)
    assert same(stack("/pvfc/xi", lambda m: m.velocity), result.xi)
    xyz = ("x", "y", "z")
    assert same(stack("/pvfc/tip", lambda m: [getattr(m.point, a) for a in xyz]),
                result.p_world)
    # the x-z task of the planar arm on the world axes x and z, y = 0
    v = stack("/pvfc/field_velocity", lambda m: [getattr(m.vector, a) for a in xyz])
    yd = stack("/pvfc/task_velocity", lambda m: [getattr(m.vector, a) for a in xyz])
    assert same(v[:, [0, 2]], result.v) and np.all(v[:, 1] == 0)
    assert same(yd[:, [0, 2]], result.ydot) and np.all(yd[:, 1] == 0)
    assert same(stack("/pvfc/distance", lambda m: m.data), result.distance)


def test_the_closest_point_is_on_the_circle_at_the_logged_distance(bag_run):
    """Oracle: the paper's circle (centre (0.26, 0) m, radius 0.085 m in x-z): the closest
    point lies on it, and its distance to the tip is the run's distance. Tolerance: the
    polyline of 256 chords sags r (1 - cos(pi / 256)) = 6.4e-6 m below the circle."""
    result, out = bag_run
    _, msgs, _ = _read(out / "rosbag")
    c = np.array([[m.point.x, m.point.y, m.point.z] for _, m in msgs["/pvfc/closest_point"]])
    r = np.hypot(c[:, 0] - 0.26, c[:, 2])
    assert np.max(np.abs(r - 0.085)) < 1e-5
    gap = np.linalg.norm(c - result.p_world, axis=1)
    assert np.max(np.abs(gap - result.distance)) < 1e-5


def test_the_bag_is_stamped_from_the_runs_start_time(bag_run):
    result, out = bag_run
    start = dt.datetime.fromisoformat(result.summary["start_time"])
    assert start.tzinfo is not None
    assert abs(start.timestamp() - result.start_time) < 1e-6
    _, msgs, bag_start = _read(out / "rosbag")
    start_ns = int(round(result.start_time * 1e9))
    assert bag_start == start_ns
    for i, (stamp, m) in enumerate(msgs["/pvfc/joint_states"]):
        assert stamp == start_ns + int(round(result.t[i] * 1e9))
        assert m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec == stamp


def test_the_bag_folder_is_replaced_as_a_unit_and_removed_when_no_longer_written(
        bag_run, tmp_path, capsys):
    _, first = bag_run
    out = tmp_path / "o"
    shutil.copytree(first, out)
    old = (out / "rosbag" / "metadata.yaml").read_bytes()
    args = ["run", "--out", str(out), "--quiet", "--set", "simulation.mode=sampled",
            "--set", "simulation.duration=0.05", "--set", "output.plots=false",
            "--set", "output.animation=false"]
    assert main([*args, "--set", "output.rosbag=true"]) == 3  # too short to converge
    new = (out / "rosbag" / "metadata.yaml").read_bytes()
    assert new != old and b"message_count: 459" in new  # 51 samples x 9 topics
    assert sorted(p.name for p in (out / "rosbag").iterdir()) == [".pvfc-output",
                                                                  "metadata.yaml",
                                                                  "rosbag.mcap"]
    assert not [p for p in out.iterdir() if p.name.startswith(".pvfc-")]
    assert main(args) == 3  # no bag this time: the listed folder goes
    assert not (out / "rosbag").exists()
    assert "rosbag" not in json.loads((out / "summary.json").read_text())["outputs"]


def test_closest_points_against_brute_force():
    from pvfc.rosbag import closest_points

    rng = np.random.default_rng(3)
    steps = np.column_stack([1.0 + rng.uniform(size=7), rng.normal(size=7)])
    curve = steps.cumsum(axis=0)  # open: its ends are far apart
    pts = rng.normal(size=(30, 2)) * 3
    got = closest_points(pts, curve)
    u = np.linspace(0, 1, 4001)
    dense = np.vstack([a + u[:, None] * (b - a) for a, b in zip(curve[:-1], curve[1:],
                                                                strict=True)])
    for p, g in zip(pts, got, strict=True):
        best = np.min(np.linalg.norm(dense - p, axis=1))
        assert np.linalg.norm(g - p) <= best + 1e-9
        assert np.min(np.linalg.norm(dense - g, axis=1)) < 1e-3  # on the polyline
    assert np.all(np.isnan(closest_points(np.array([[np.nan, 0.0]]), curve)))


def test_the_sweep_writes_columns_json_beside_results_csv(tmp_path):
    """A folder whose one cell is done (no cluster needed): the sweep resumes, runs nothing,
    and writes columns.json for results.csv's header."""
    from pvfc.sweep import plan_cells, run_sweep
    from pvfc.sweep.journal import _ResultsFile

    base = ["simulation.mode=sampled", "simulation.duration=0.05"]
    grid = {"controller.Kv": [5.0]}
    (cell,) = plan_cells(None, grid, base_overrides=base)
    f = _ResultsFile(tmp_path, list(grid))
    try:
        f.append({"cell_id": cell.cell_id, "status": "ok", "overrides": {"controller.Kv": 5.0},
                  "controller.Kv": 5.0, "contour_error_rms": 1e-3})
    finally:
        f.close()
    report = run_sweep(None, grid, base_overrides=base, out_dir=tmp_path)
    assert report.counts["ran"] == 0 and report.paths["columns"] == tmp_path / "columns.json"
    header = (tmp_path / "results.csv").read_text().splitlines()[0].split(",")
    doc = json.loads((tmp_path / "columns.json").read_text())
    assert doc["file"] == "results.csv" and doc["schema_version"] == 1
    assert list(doc["columns"]) == header  # every column, in order, names unchanged
    cols = doc["columns"]
    assert cols["controller.Kv"]["unit"] == "N m"
    assert cols["contour_error_rms"]["unit"] == "m"
    assert cols["field_error_rms"]["unit"] == "m/s" and cols["cell_time"]["unit"] == "s"
    assert cols["status"]["unit"] is None and cols["status"]["description"]
