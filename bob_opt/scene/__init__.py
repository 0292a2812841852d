"""The scene: props placed in the base frame, as the collision world and planner see them."""

from bob_opt.scene.library import Holder, pick_and_place_scene, pose

__all__ = ["Holder", "pick_and_place_scene", "pose"]
