"""The scene: props placed in the base frame, as the collision world and planner see them."""

from __future__ import annotations

from typing import TYPE_CHECKING

from bob_opt._lazy import attach

if TYPE_CHECKING:
    from bob_opt.scene.library import Holder, pick_and_place_scene, pose

__getattr__, __dir__, __all__ = attach(__name__, {
    "Holder": "bob_opt.scene.library",
    "pick_and_place_scene": "bob_opt.scene.library",
    "pose": "bob_opt.scene.library",
})
