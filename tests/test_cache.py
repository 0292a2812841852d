"""The cache of generated text (the emulated arm's MJCF): what it returns is what the
generator makes, and any change of input is a new entry."""

from __future__ import annotations

import pytest

from bob_opt import _cache
from bob_opt.physics import mjcf


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("BOB_OPT_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(_cache, "_MEMORY", {})
    return tmp_path / "cache"


def test_the_cached_mjcf_is_the_generated_one_and_read_back_from_disk(cache, model, monkeypatch):
    scene = {"tool": "pen", "obstacles": [], "objects": []}
    first = mjcf.build_mjcf(model, scene)
    assert first == mjcf._generate(model, scene, None)
    (entry,) = (cache / "mjcf").iterdir()
    monkeypatch.setattr(_cache, "_MEMORY", {})
    monkeypatch.setattr(mjcf, "_generate", lambda *a: pytest.fail("generated again"))
    assert mjcf.build_mjcf(model, scene) == first  # from the file
    assert entry.read_text() == first


def test_another_scene_payload_or_model_is_another_entry(cache, model):
    from dataclasses import replace

    mjcf.build_mjcf(model)
    mjcf.build_mjcf(model, {"tool": "standard", "obstacles": [], "objects": []})
    mjcf.build_mjcf(model, None, (0.01, [0.0, 0.0, 0.0]))
    heavier = replace(model, name=model.name + " (renamed)")
    assert 'model="OpenMANIPULATOR-X (renamed)"' in mjcf.build_mjcf(heavier)
    assert len(list((cache / "mjcf").iterdir())) == 4


def test_a_change_of_the_generating_code_is_another_key(monkeypatch):
    before = _cache.source_digest("model")
    monkeypatch.setattr(_cache, "_DIGESTS", {})
    monkeypatch.setattr(_cache, "_ROOT", _cache._ROOT)  # same tree: same digest
    assert _cache.source_digest("model") == before
    assert _cache.source_digest("model", "collision") != before


def test_off_or_unwritable_only_means_making_it_again(tmp_path, monkeypatch, model):
    monkeypatch.setattr(_cache, "_MEMORY", {})
    monkeypatch.setenv("BOB_OPT_CACHE", "off")
    assert _cache.folder() is None
    assert _cache.cached_text("t", "k", lambda: "made") == "made"
    blocked = tmp_path / "file"
    blocked.write_text("")
    monkeypatch.setattr(_cache, "_MEMORY", {})
    monkeypatch.setenv("BOB_OPT_CACHE", str(blocked / "cache"))
    assert _cache.cached_text("t", "k", lambda: "made again") == "made again"


def test_a_generated_sphere_cover_is_kept_exactly_and_read_back(cache, monkeypatch):
    """A cover not in spheres.json (a held cube's) is made once per machine: the cached
    one is the computed one to the last bit, and a second process only reads it."""
    import numpy as np

    from bob_opt.collision import geometry, spheres

    monkeypatch.setattr(spheres, "_MEMO", {})
    mesh = geometry.cube(0.021)
    made = spheres.cover(mesh, *spheres.settings_for(None))
    first = spheres.spheres_for(mesh)
    np.testing.assert_array_equal(first.centres, made.centres)
    np.testing.assert_array_equal(first.radii, made.radii)
    (entry,) = (cache / "spheres").iterdir()
    monkeypatch.setattr(_cache, "_MEMORY", {})
    monkeypatch.setattr(spheres, "_MEMO", {})
    monkeypatch.setattr(spheres, "cover", lambda *a: pytest.fail("covered again"))
    again = spheres.spheres_for(mesh)
    np.testing.assert_array_equal(again.centres, made.centres)
    np.testing.assert_array_equal(again.radii, made.radii)
