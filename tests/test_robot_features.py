"""The feature vector, the action order and the ROS LaserScan adapter on hand-made scans."""

import math

import numpy as np
import pytest

from jaxnav.errors import JaxnavError
from jaxnav.robot import features as F


def test_action_order_and_quantisation():
    assert F.ACTION_ANGLES_DEG == (0.0, 45.0, 90.0, -45.0, -90.0)
    turns = np.radians([0, 44, 46, 80, 100, 179, -30, -70, -170])
    assert np.asarray(F.nearest_action(turns, np)).tolist() == [0, 1, 1, 2, 2, 2, 3, 4, 4]
    np.testing.assert_allclose(np.asarray(F.action_turn(np.arange(5))), np.radians(F.ACTION_ANGLES_DEG), atol=1e-6)
    np.testing.assert_allclose(np.asarray(F.action_turn(np.array([1, 4]), -1.0)), np.radians([-45, 90]), atol=1e-6)


def _scan(section_values, per=90):
    return np.repeat(np.asarray(section_values, float), per)


def test_laserscan_sections_known_means():
    values = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]
    r = _scan(values)
    r[0:45] = 0.5  # section 0: half 0.5, half 1.0 -> 0.75
    f = F.features_from_laserscan(r, -math.pi / 2, math.pi / 720, 2.0, 0.3, -1.0, 3)
    assert f.shape == (12,) and f.dtype == np.float32
    np.testing.assert_allclose(f[:8], [0.75, 2, 3, 4, 5, 6, 7, 8], atol=1e-6)
    np.testing.assert_allclose(f[8:], [2.0, 0.3, -1.0, 3.0], atol=1e-6)


def test_laserscan_wider_scan_is_cut_and_inf_is_max_range():
    inc = math.radians(0.25)  # a Hokuyo UTM-30LX: 1081 beams over 270 deg
    angles = -math.radians(135) + inc * np.arange(1081)
    r = np.full(1081, 9.0)
    inside = (angles >= -math.pi / 2 - inc / 2) & (angles < math.pi / 2 - inc / 2)
    assert inside.sum() == 720
    idx = np.flatnonzero(inside)
    r[idx[:90]] = np.inf  # no return -> range_max
    r[idx[90:180]] = -np.inf  # too close -> 0
    r[idx[180:270]] = 45.0  # beyond range_max -> range_max
    f = F.features_from_laserscan(r, -math.radians(135), inc, 1.0, 0.0, 0.0, 0, range_max=30.0)
    np.testing.assert_allclose(f[:8], [30, 0, 30, 9, 9, 9, 9, 9], atol=1e-5)
    rev = F.features_from_laserscan(r[::-1], math.radians(135), -inc, 1.0, 0.0, 0.0, 0, range_max=30.0)
    np.testing.assert_allclose(rev, f, atol=1e-5)  # a scan listed left to right gives the same features


def test_laserscan_errors_are_one_line():
    good = _scan(range(8))
    with pytest.raises(JaxnavError, match=r"719 of its 719 beams .* expected 720"):
        F.features_from_laserscan(good[:719], -math.pi / 2, math.pi / 720, 1.0, 0.0, 0.0, 0)
    bad = good.copy()
    bad[100] = np.nan
    with pytest.raises(JaxnavError, match=r"1 NaN range\(s\).*beam 100") as err:
        F.features_from_laserscan(bad, -math.pi / 2, math.pi / 720, 1.0, 0.0, 0.0, 0)
    assert "\n" not in str(err.value)
    with pytest.raises(JaxnavError, match="angle_increment"):
        F.features_from_laserscan(good, -math.pi / 2, 0.0, 1.0, 0.0, 0.0, 0)
    with pytest.raises(JaxnavError, match="prev_action"):
        F.features_from_laserscan(good, -math.pi / 2, math.pi / 720, 1.0, 0.0, 0.0, 5)


def test_goal_terms_relative_and_world():
    d, a = F.goal_terms(0.0, 0.0, math.pi / 2, 1.0, 1.0, "relative", np)
    assert d == pytest.approx(math.sqrt(2)) and a == pytest.approx(-math.pi / 4)
    _, w = F.goal_terms(0.0, 0.0, math.pi / 2, -1.0, 0.0, "world", np)
    assert w == pytest.approx(math.pi)


def test_sim_features_match_laserscan_adapter():
    rng = np.random.default_rng(0)
    r = rng.uniform(0, 30, 720)
    sim = np.asarray(F.assemble(F.section_means(r[None], 8, np), [1.5], [0.2], [3.5], [2], np))[0]
    ros = F.features_from_laserscan(r, -math.pi / 2, math.pi / 720, 1.5, 0.2, 3.5, 2)
    np.testing.assert_allclose(sim, ros, atol=1e-5)  # the heading is wrapped in both
