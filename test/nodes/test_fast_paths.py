"""The scalar fast paths give numpy's bits: wrap_angle of a float against its array path, the laws'
2-vector norm against np.linalg.norm (trajectories must not change with them)."""

from __future__ import annotations

import math

import numpy as np

from swarm_formation.core.control.laws import norm2
from swarm_formation.core.geometry import wrap_angle


def test_scalar_wrap_angle_equals_the_array_path_bit_for_bit():
    rng = np.random.default_rng(7)
    xs = np.concatenate([rng.uniform(-60.0, 60.0, 20000), rng.normal(0.0, 1e-3, 2000),
                         [math.pi, -math.pi, 3 * math.pi, -3 * math.pi, 0.0, -0.0, 2 * math.pi, 1e-300]])
    arrays = wrap_angle(xs)  # the numpy path
    scalars = np.array([wrap_angle(float(x)) for x in xs])
    np.testing.assert_array_equal(scalars, arrays)
    assert wrap_angle(math.pi) == math.pi and wrap_angle(-math.pi) == math.pi  # (-pi, pi]
    assert type(wrap_angle(np.float64(4.0))) is float


def test_two_vector_norm_equals_numpys_bit_for_bit():
    v = np.random.default_rng(8).normal(0.0, 5.0, (20000, 2))
    assert all(norm2(x) == float(np.linalg.norm(x)) for x in v)
