"""Collision geometry (meshes/), the FCL collision world and swept checks."""
