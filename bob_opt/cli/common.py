"""What several subcommands share."""

from __future__ import annotations

import math

from bob_opt.errors import InputError


def add_velocity_gains(parser, help: str) -> None:
    """The ``--velocity-gains P I`` option on ``parser`` (read by :func:`velocity_gains`)."""
    parser.add_argument("--velocity-gains", type=int, nargs=2, default=None, metavar=("P", "I"),
                        help=help)


def payload_mass(given: float | None, rated: float | None, none: str = "") -> float:
    """``--payload KG`` checked: a mass > 0 and at most the arm model's ``rated`` payload
    (when it gives one); 0.0 for None. ``none``: how to say no payload, if 0 may be
    given for it (else 0 is an error)."""
    if given is None or (none and given == 0):
        return 0.0
    if not 0 < given <= (rated or math.inf):
        most = f" and at most the arm's rated {rated:g}" if rated else ""
        raise InputError("--payload", f"a mass in kg, > 0{most}{none}, got {given:g}")
    return float(given)


def velocity_gains(given) -> tuple[int, int] | None:
    """``--velocity-gains P I`` checked: two register values in 0..16383, or None."""
    if given is None:
        return None
    p, i = given
    if not all(0 <= g <= 16383 for g in (p, i)):
        raise InputError("--velocity-gains", f"expected Velocity P and I Gain in 0..16383, got {p} {i}")
    return int(p), int(i)
