"""Sphere covers, the bounds built on them, and the fast paths that use them: each
checked against FCL or against the pure-Python search it replaces."""

import json

import numpy as np
import pytest
import trimesh

from bob_opt.collision import geometry
from bob_opt.collision.meshes import MESH_DIR, load_mesh
from bob_opt.collision.spheres import (LEAF, SLACK, SPHERE_FILE, SphereSet, cover, file_digest,
                                       settings_for)
from bob_opt.collision.swept import check_path
from bob_opt.collision.world import CollisionWorld
from bob_opt.planning.astar import astar
from bob_opt.planning.grid import GridSpec, build_grid

from scenes import pick_world
from bob_opt.model.arm_model import default_model

MODEL = default_model()

COVERS = json.loads((MESH_DIR / SPHERE_FILE).read_text())["bodies"]


def _solid_points(mesh: trimesh.Trimesh, n: int, rng) -> np.ndarray:
    """Points of the solid: on its surface (where a cover is tightest) and inside."""
    surface, _ = trimesh.sample.sample_surface(mesh, n, seed=int(rng.integers(1 << 30)))
    lo, hi = mesh.bounds
    box = rng.uniform(lo, hi, (4 * n, 3))
    inside = box[mesh.contains(box)][:n]
    return np.vstack([surface, mesh.vertices, inside])


def _covered(spheres: SphereSet, pts: np.ndarray) -> np.ndarray:
    d = np.linalg.norm(pts[:, None, :] - spheres.centres[None], axis=-1) - spheres.radii[None]
    return d.min(axis=1) <= 1e-12


def _outside_by(mesh, spheres: SphereSet, rng, per_sphere: int = 24) -> float:
    """How far [m] random points of the spheres (on their boundaries) are outside the
    solid, at most."""
    u = rng.normal(size=(len(spheres), per_sphere, 3))
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    pts = (spheres.centres[:, None] + spheres.radii[:, None, None] * u).reshape(-1, 3)
    sd = trimesh.proximity.signed_distance(mesh, pts)  # positive inside
    return float(max(0.0, -sd.min()))


def test_every_robot_and_tool_file_has_a_fresh_cover():
    files = sorted(str(p.relative_to(MESH_DIR)) for p in MESH_DIR.rglob("*.stl")
                   if not str(p.relative_to(MESH_DIR)).startswith("props/"))
    assert sorted(COVERS) == files
    for rel in files:
        assert COVERS[rel]["sha256"] == file_digest(MESH_DIR / rel), rel


@pytest.mark.parametrize("rel", sorted(COVERS))
def test_committed_cover_contains_the_solid_with_bounded_slack(rel, rng):
    mesh = load_mesh(MESH_DIR / rel)
    slack = COVERS[rel]["slack"]
    assert (slack, COVERS[rel]["leaf"]) == settings_for(rel)
    spheres = SphereSet.from_list(COVERS[rel]["spheres"], slack)
    pts = _solid_points(mesh, 3000, rng)
    assert _covered(spheres, pts).all(), f"{rel}: {np.sum(~_covered(spheres, pts))} points uncovered"
    assert _outside_by(mesh, spheres, rng) <= slack + 1e-6, rel


def test_cover_of_a_fresh_mesh_is_deterministic_and_holds(rng):
    cube = geometry.cube(0.025)
    a, b = cover(cube), cover(cube)
    np.testing.assert_array_equal(a.centres, b.centres)
    np.testing.assert_array_equal(a.radii, b.radii)
    assert _covered(a, _solid_points(cube, 4000, rng)).all()
    assert _outside_by(cube, a, rng) <= SLACK + 1e-9
    # a coarser slack needs fewer spheres
    assert len(cover(cube, slack=0.008)) < len(a)
    with pytest.raises(ValueError):
        cover(cube, slack=LEAF)


def test_bounds_never_exceed_fcl_and_are_tight_near_contact(rng, model):
    world = pick_world()
    qs = rng.uniform(model.lower, model.upper, (300, 4))
    T = world.body_transforms(qs)
    bounds = world.clearance_bounds(T, refine_below=0.02)
    pairs = world.checked_pairs
    gaps = []
    for k in range(0, len(qs), 3):
        exact = world.clearance(qs[k])
        lower = bounds[k].min()
        assert lower <= exact.distance + 1e-9
        if 0.0 < exact.distance < 0.015:
            gaps.append(exact.distance - lower)
    assert gaps and max(gaps) <= 2 * SLACK + 0.011  # base by its box: its own slack too
    assert len(pairs) == bounds.shape[1]


def test_sphere_world_answers_exactly_as_fcl_alone(rng, model):
    fast, fcl_only = pick_world(), pick_world(spheres=False)
    qs = rng.uniform(model.lower, model.upper, (400, 4))
    a, b = fast.in_collision_batch(qs), fcl_only.in_collision_batch(qs)
    assert [set(r.pairs) for r in a] == [set(r.pairs) for r in b]
    assert 0 < sum(r.colliding for r in a) < len(qs)
    assert list(fast.collision_free_batch(qs)) == [not r.colliding for r in b]


def test_swept_check_agrees_with_the_fcl_advancement(rng, model):
    fast, fcl_only = pick_world(), pick_world(spheres=False)
    agree = hits = 0
    for _ in range(40):
        qa, qb = rng.uniform(model.lower * 0.6, model.upper * 0.6, (2, 4))
        if fast.in_collision(qa).colliding:
            continue
        a, b = check_path(fast, [qa, qb]), check_path(fcl_only, [qa, qb])
        assert a.ok == b.ok
        hits += not a.ok
        if a.ok and b.min_clearance < 0.05:
            # the exact minimum over at least the points FCL's advancement visits
            assert a.min_clearance <= b.min_clearance + 1e-9
            assert a.min_clearance >= b.min_clearance - 0.01
        agree += 1
    assert agree >= 20 and 0 < hits < agree


def test_compiled_search_equals_the_python_search(model):
    from bob_opt.scene.library import pick_and_place_scene

    world = CollisionWorld(MODEL, obstacles=pick_and_place_scene())
    spec = GridSpec.for_model(model)
    grid = build_grid(spec, model, world.tool, list(world.obstacles), [1.2], 0.02)
    rng = np.random.default_rng(3)
    free = np.argwhere(~grid.occupied)
    for _ in range(6):
        a, b = (tuple(int(v) for v in free[i]) for i in rng.choice(len(free), 2))
        fast, slow = astar(grid, a, b), astar(grid, a, b, compiled=False)
        np.testing.assert_array_equal(fast.cells, slow.cells)
        assert fast.expansions == slow.expansions
        assert fast.cost == pytest.approx(slow.cost, abs=1e-12)


def test_an_edited_mesh_file_makes_its_cover_stale_and_is_covered_on_use(tmp_path):
    import shutil

    from bob_opt.collision.spheres import stale_covers

    shutil.copytree(MESH_DIR, tmp_path / "meshes")
    rels = sorted(COVERS)
    assert stale_covers(tmp_path / "meshes", rels) == []
    finger = tmp_path / "meshes" / "tools" / "standard_finger.stl"
    mesh = load_mesh(finger)
    mesh.apply_translation([0.0, 0.0, 0.002])
    finger.write_bytes(trimesh.exchange.stl.export_stl(mesh))
    assert stale_covers(tmp_path / "meshes", rels) == ["tools/standard_finger.stl"]
    # a world on that folder covers the edited finger itself and still agrees with FCL
    world = CollisionWorld(MODEL, mesh_dir=tmp_path / "meshes")
    plain = CollisionWorld(MODEL, mesh_dir=tmp_path / "meshes", spheres=False)
    qs = np.random.default_rng(5).uniform(world.model.lower, world.model.upper, (200, 4))
    assert list(world.collision_free_batch(qs)) == [not r.colliding for r in plain.in_collision_batch(qs)]
