"""The scene: props placed in the base frame, as the collision world and planner see them."""

from __future__ import annotations

from typing import TYPE_CHECKING

from bob_opt._lazy import attach

if TYPE_CHECKING:
    from bob_opt.scene.library import Holder, pick_and_place_scene, pose

#: The public names: those imported for type checkers above, each loaded on first use.
__getattr__, __dir__, __all__ = attach(__name__)
