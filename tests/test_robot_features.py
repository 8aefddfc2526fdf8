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
    with pytest.raises(JaxnavError, match=r"do not cover \[-90, \+90\) deg: nothing between 89.5 and 90 deg .*719 beams"):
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


# --- any scanner layout: the sections against a per-beam loop, and the 720 beams bit for bit as before ---

LAYOUTS = {  # name: (angle_min, angle_increment, beams)
    "UTM-30LX 720": (-math.pi / 2, math.pi / 720, 720),
    "UTM-30LX 1081": (-math.radians(135), math.radians(0.25), 1081),
    "TurtleBot3 LDS-01 (from 0)": (0.0, math.radians(1.0), 360),
    "TurtleBot3 LDS-01 (from -180)": (-math.pi, math.radians(1.0), 360),
    "SICK LMS1xx 0.5 deg": (-math.radians(135), math.radians(0.5), 541),
    "SICK LMS1xx 1 deg": (-math.radians(135), math.radians(1.0), 271),
    "SICK LMS1xx 0.5 deg, left to right": (math.radians(135), -math.radians(0.5), 541),
    "URG-04LX 682": (-2.0862, 0.00613592, 682),
    "URG-04LX 726": (-2.2243, 0.00613592, 726),
    "UTM-30LX 1081, float32 fields": (float(np.float32(-math.radians(135))), float(np.float32(math.radians(0.25))),
                                       1081),
    "180 beams at 1 deg": (-math.pi / 2, math.pi / 180, 180),
}


def _reference_sections(ranges, angle_min, inc, range_max):
    """The obvious per-beam loop: wrap each beam's angle, find its 22.5-deg section, average the cleaned ranges."""
    eps = min(F.ANGLE_TOLERANCE, abs(inc) / 4)
    sums, counts = [0.0] * 8, [0] * 8
    for i, r in enumerate(ranges):
        a = angle_min + i * inc
        while a >= math.pi:
            a -= 2 * math.pi
        while a < -math.pi:
            a += 2 * math.pi
        for k in range(8):
            lo = math.radians(-90 + 22.5 * k) - eps
            if lo <= a < lo + math.radians(22.5):
                sums[k] += range_max if r == math.inf else 0.0 if r == -math.inf else min(max(r, 0.0), range_max)
                counts[k] += 1
    return np.array(sums) / np.array(counts), counts


@pytest.mark.parametrize("name", list(LAYOUTS))
def test_laserscan_any_layout_matches_a_per_beam_loop(name):
    angle_min, inc, n = LAYOUTS[name]
    rng = np.random.default_rng(n)
    r = rng.uniform(0.1, 12.0, n)
    r[rng.random(n) < 0.05] = np.inf
    r[rng.random(n) < 0.05] = -np.inf
    r[rng.random(n) < 0.05] = 40.0  # beyond range_max
    want, counts = _reference_sections(r.tolist(), angle_min, inc, 30.0)
    assert min(counts) >= 22  # every section sees its beams (23 / 22 alternate at 1 deg)
    f = F.features_from_laserscan(r, angle_min, inc, 1.0, 0.2, 0.3, 1, range_max=30.0)
    np.testing.assert_allclose(f[:8], want, rtol=1e-6)
    np.testing.assert_allclose(f[8:], [1.0, 0.2, 0.3, 1.0], atol=1e-6)


def test_laserscan_beams_behind_the_robot_are_ignored():
    angle_min, inc, n = LAYOUTS["TurtleBot3 LDS-01 (from 0)"]
    r = np.full(n, 2.0)
    r[91:270] = np.nan  # behind: 91..269 deg (NaN there is never read)
    r[0:90] = 4.0  # 0..89 deg: the left half
    f = F.features_from_laserscan(r, angle_min, inc, 1.0, 0.0, 0.0, 0)
    np.testing.assert_allclose(f[:8], [2, 2, 2, 2, 4, 4, 4, 4], atol=1e-6)


def _features_before(ranges, angle_min, angle_increment, goal_distance, goal_angle, heading, prev_action,
                     range_max=30.0):
    """The 720-beam-only adapter as it was (sections from exactly 720 beams in [-90, +90) deg), kept as a reference."""
    r = np.asarray(ranges, np.float64).ravel()
    inc = float(angle_increment)
    angles = float(angle_min) + inc * np.arange(r.size)
    if inc < 0:
        r, angles = r[::-1], angles[::-1]
    half = abs(inc) / 2
    keep = (angles >= -math.pi / 2 - half) & (angles < math.pi / 2 - half)
    assert int(keep.sum()) == 720
    r = r[keep]
    r = np.where(np.isposinf(r), range_max, np.where(np.isneginf(r), 0.0, r))
    r = np.clip(r, 0.0, range_max)
    sections = F.section_means(r, 8, np)
    return np.asarray(F.assemble(sections, goal_distance, goal_angle, heading, int(prev_action), np), np.float32)


@pytest.mark.parametrize("name", ["UTM-30LX 720", "UTM-30LX 1081", "UTM-30LX 1081, float32 fields"])
@pytest.mark.parametrize("reverse", [False, True])
def test_laserscan_720_beams_bit_identical_to_before(name, reverse):
    angle_min, inc, n = LAYOUTS[name]
    if reverse:
        angle_min, inc = angle_min + (n - 1) * inc, -inc
    rng = np.random.default_rng(7)
    r = rng.uniform(0.0, 35.0, n) ** 1.3 / 10
    r[rng.random(n) < 0.03] = np.inf
    r[rng.random(n) < 0.03] = -np.inf
    got = F.features_from_laserscan(r, angle_min, inc, 2.5, -0.4, 3.0, 4)
    np.testing.assert_array_equal(got, _features_before(r, angle_min, inc, 2.5, -0.4, 3.0, 4))


def test_laserscan_not_covering_or_empty_section_is_one_line_error():
    sick = np.ones(251)  # 250 deg at 1 deg from -80 deg: the 10 deg on the right are unseen
    with pytest.raises(JaxnavError, match=r"nothing between -90 and -80 deg \(angle_min=-1.39626, angle_increment="
                                          r"0.0174533, 251 beams\)") as err:
        F.features_from_laserscan(sick, math.radians(-80), math.radians(1), 1.0, 0.0, 0.0, 0)
    assert "\n" not in str(err.value)
    with pytest.raises(JaxnavError, match=r"nothing between -90 and 90 deg"):  # all behind the robot
        F.features_from_laserscan(np.ones(90), math.radians(91), math.radians(1), 1.0, 0.0, 0.0, 0)
    with pytest.raises(JaxnavError, match=r"nothing between -90 and 0 deg"):  # 0..99 deg: only the left half
        F.features_from_laserscan(np.ones(100), 0.0, math.radians(1), 1.0, 0.0, 0.0, 0)
    coarse = np.ones(7)  # 30 deg apart from -90: no gap wider than a beam, but sections 3 and 7 hold none
    with pytest.raises(JaxnavError, match=r"no beam in section 3 \[-22.5, 0\) deg \(angle_min=-1.5708, "
                                          r"angle_increment=0.523599, 7 beams\)"):
        F.features_from_laserscan(coarse, -math.pi / 2, math.radians(30), 1.0, 0.0, 0.0, 0)
    nan_behind_ok = np.ones(360)
    nan_behind_ok[180] = np.nan
    F.features_from_laserscan(nan_behind_ok, 0.0, math.radians(1), 1.0, 0.0, 0.0, 0)
    nan_in_front = nan_behind_ok.copy()
    nan_in_front[300] = np.nan  # -60 deg
    with pytest.raises(JaxnavError, match=r"1 NaN range\(s\) in \[-90, \+90\) deg \(first at beam 300; angle_min=0, "
                                          r"angle_increment=0.0174533, 360 beams\)"):
        F.features_from_laserscan(nan_in_front, 0.0, math.radians(1), 1.0, 0.0, 0.0, 0)


def test_section_means_by_blocks_and_gathers():
    r = np.arange(720, dtype=np.float32)[None] * 0.01
    blocks, _ = F.beam_sections(-math.pi / 2, math.pi / 720, 720)
    np.testing.assert_array_equal(np.asarray(F.section_means_by(r, blocks)), np.asarray(F.section_means(r)))
    sec, _ = F.beam_sections(-math.pi / 2, math.pi / 180, 180)
    assert sec[:24].tolist() == [0] * 23 + [1]  # -90..-68 deg in section 0, -67 deg in section 1
    r = np.random.default_rng(1).uniform(0, 5, (3, 180)).astype(np.float32)
    want = np.stack([r[:, sec == k].mean(-1) for k in range(8)], -1)
    np.testing.assert_allclose(np.asarray(F.section_means_by(r, sec)), want, rtol=1e-6)
    np.testing.assert_allclose(F.section_means_by(r, sec, np), want, rtol=1e-6)
    with pytest.raises(JaxnavError, match="scan sections: section 3 holds no beam"):
        F.section_means_by(np.ones(3), np.array([0, 1, 2]), np)
