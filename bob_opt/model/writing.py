"""An arm model written back as a model file: what ``bob identify`` leaves.

:func:`model_toml` gives the TOML text of an :class:`ArmModel`, every number as Python's
shortest round-trip repr, so that :func:`bob_opt.model.loading.load` of the text gives
the same model (tested). Comments are not kept: a header says where the file came from.
"""

from __future__ import annotations

import json
from dataclasses import fields

from bob_opt.model.arm_model import ArmModel


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string
    return "[" + ", ".join(_value(x) for x in v) + "]"


def _table(header: str, items: dict) -> list[str]:
    return [header] + [f"{k} = {_value(v)}" for k, v in items.items() if v is not None] + [""]


def model_toml(model: ArmModel, header: str = "") -> str:
    """The model file of ``model``; ``header`` becomes its first comment lines."""
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    lines += [f"name = {_value(model.name)}", f"rest_pose = {_value(list(model.rest_pose))}"]
    if model.rated_payload is not None:
        lines.append(f"rated_payload = {_value(model.rated_payload)}")
    lines.append("")
    lines += _table("[servo]", {f.name: getattr(model.servo, f.name) for f in fields(model.servo)})
    for m in model.masses:
        lines += _table("[[masses]]", {"frame": m.frame, "mass": m.mass, "com": list(m.com),
                                       "inertia": list(m.inertia) if m.inertia else None})
    for row in model.chain:
        lines += _table("[[chain]]", {"frame": row.frame, "alpha": row.alpha, "a": row.a,
                                      "theta": row.theta, "d": row.d,
                                      "joint": None if row.joint is None else row.joint + 1})
    for j in model.joints:
        items = {f.name: getattr(j, f.name) for f in fields(j)}
        if not items["trajectory_velocity"]:
            items["trajectory_velocity"] = None  # velocity_limit
        lines += _table("[[joints]]", items)
    g = model.gripper
    lines += _table("[gripper]", {f.name: getattr(g, f.name) for f in fields(g)})
    for name, tool in model.tools.items():
        lines += _table(f"[tools.{name}]", {"description": tool.description, "L4": tool.L4,
                                           "L5": tool.L5})
    return "\n".join(lines)
