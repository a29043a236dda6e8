"""Public helpers that nothing inside pvfc calls (documented API, tested here)."""

from __future__ import annotations

import numpy as np
import pytest

from pvfc import fields
from pvfc.config import read_yaml
from pvfc.result import Result


def test_pose_field_position_field_is_its_translational_part():
    pose = fields.make({"type": "pose", "k_R": 2.0, "rpy": [0.1, -0.2, 0.3],
                        "position": {"type": "circle3d", "center": [0.4, 0.0, 0.3],
                                     "radius": 0.1}})
    pos = pose.position_field
    assert pos.kind == "position" and pos.dim == 3 and pos.type_name == "circle3d"
    rng = np.random.default_rng(0)
    for y in pose.sample(rng, 10):  # equal by construction: the pose calls its position field
        np.testing.assert_array_equal(pos.velocity(y[:3]), pose.velocity(y)[:3])
        assert pos.distance(y[:3]) == pose.distance(y)
    np.testing.assert_array_equal(pos.curve_points(16), pose.curve_points(16))


def test_spline_closest_parameter_locates_the_foot_point():
    spec = read_yaml("fields/spline.yaml")["field"]
    f = fields.make(spec)
    pts = np.asarray(spec["points"], dtype=float)
    L = np.linalg.norm(np.diff(np.vstack([pts, pts[:1]]), axis=0), axis=1).sum()  # chord length
    n = 40
    curve = f.curve_points(n)
    fine = f.curve_points(4 * n)

    def gap(a, b):  # distance of two parameters on the periodic [0, L)
        d = abs(a - b) % L
        return min(d, L - d)

    for k, c in enumerate(curve):
        s = f.closest_parameter(c)
        assert 0.0 <= s <= L
        assert gap(s, k * L / n) < 1e-9 * L, k  # on the curve: s = k L / n
        # moved along the normal, within the tube where the foot is unique: the same foot
        t = fine[(4 * k + 1) % (4 * n)] - fine[4 * k - 1]
        normal = np.array([t[1], -t[0]]) / np.linalg.norm(t)
        for delta in (-0.002, 0.002):  # [m]; the tube half-width is 4.7e-3 m here
            y = c + delta * normal
            # the normal from a chord of two neighbours: its error ~(L / 4n)^2 curvature moves
            # the foot by ~1e-3 of the offset
            assert gap(f.closest_parameter(y), s) < 1e-4 * L, (k, delta)
            assert f.distance(y) == pytest.approx(abs(delta), rel=1e-3)


@pytest.mark.parametrize("ny", [2, 3, 12])
def test_result_task_position_is_the_position_part_of_y(ny):
    N, n, m = 5, 2, min(ny, 6)
    rng = np.random.default_rng(1)
    y = rng.normal(size=(N, ny))
    z = np.zeros((N, n))
    res = Result(t=np.arange(N) * 0.1, q=z, qd=z, q_meas=z, y=y, ydot=np.zeros((N, m)),
                 v=np.zeros((N, m)), omega_d=z, xi=z, tau=z, distance=np.zeros(N))
    np.testing.assert_array_equal(res.task_position, y[:, : min(ny, 3)])
