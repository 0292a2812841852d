"""Reachability by pitch: the sampled region against the closed form, and the nearest
reachable spot in an unreachable pick's error."""

import math

import numpy as np
import pytest

import bob_opt
from bob_opt.errors import InputError, UnreachableError
from bob_opt.ik.closed_form import solve_closed_form
from bob_opt.ik.reach import R_STEP, Z_STEP, reachable


@pytest.mark.parametrize("pitch_deg", [90.0, 45.0, 0.0])
def test_the_sampled_region_is_the_closed_forms_reach(pitch_deg):
    pitch = math.radians(pitch_deg)
    region = bob_opt.reachable(pitch=pitch)
    rng = np.random.default_rng(int(pitch_deg))
    lo, hi = region.z_range()
    for z in rng.uniform(lo, hi, 25):
        z = region.heights[int(round((z - region.heights[0]) / Z_STEP))]
        for a, b in region.radial_bounds(z):
            th = rng.uniform(-1.0, 1.0)
            inside = [((a + b) / 2) * math.cos(th), ((a + b) / 2) * math.sin(th), z]
            assert region.contains(inside)
            beyond = [(b + 2 * R_STEP) * math.cos(th), (b + 2 * R_STEP) * math.sin(th), z]
            assert not region.contains(beyond)  # the interval ends where the reach does
            assert solve_closed_form(np.array([b, 0.0, z]), pitch).ok
    assert region.radial_bounds(hi + 10 * Z_STEP) == []


def test_the_nearest_spot_is_reachable_and_nearer_than_the_rest():
    region = reachable(pitch=math.pi / 2)
    target = np.array([0.20, 0.17, 0.02])  # 26 cm out, low: out of reach straight down
    assert not region.contains(target)
    near = region.nearest(target)
    assert region.contains(near)
    assert math.atan2(near[1], near[0]) == pytest.approx(math.atan2(target[1], target[0]))
    # no sampled point of the region at this azimuth is nearer
    d = np.linalg.norm(near - target)
    for z, ivs in zip(region.heights, region.intervals):
        for a, b in ivs:
            r = min(max(math.hypot(*target[:2]), a), b)
            assert math.hypot(r - math.hypot(*target[:2]), z - target[2]) >= d - 1e-12
    inside = np.array([0.15, 0.0, 0.05])
    assert np.linalg.norm(region.nearest(inside) - inside) <= Z_STEP


def test_bad_input_is_named():
    with pytest.raises(InputError, match="pitch"):
        reachable(pitch=float("nan"))
    with pytest.raises(InputError, match="where"):
        reachable("not a scene", pitch=1.0)
    with pytest.raises(InputError, match="point"):
        reachable(pitch=1.0).nearest([0.1, 0.2])


def test_a_pick_out_of_reach_says_where_the_nearest_reachable_spot_is():
    scene = bob_opt.Scene()
    scene.add_holder("far", 0.25, 0.0)
    scene.add_cube("red", on="far")
    with pytest.raises(UnreachableError) as exc:
        bob_opt.plan(scene, [bob_opt.Pick("red", pitch=math.pi / 2)])
    msg = str(exc.value)
    assert "cannot be reached at pitch 90 deg" in msg and "the nearest tip position it reaches" in msg
    near = np.array([float(v) for v in msg.split("reaches at that pitch is (")[1].split(")")[0].split(",")])
    assert reachable(scene, math.pi / 2).contains(near)


def test_the_readmes_kinematics_example_gives_what_its_comments_say():
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    block = re.search(r"```python\n(.*?)```", text.split("### Kinematics API", 1)[1], re.S).group(1)
    names: dict = {}
    exec(block, names)
    assert names["region"].radial_bounds(0.05) == [(0.0, 0.2265)]
    np.testing.assert_allclose(names["region"].nearest([0.25, 0.0, 0.05]), [0.231, 0.0, 0.041],
                               atol=1e-9)
