"""What several subcommands share."""

from __future__ import annotations

from bob_opt.errors import InputError


def add_velocity_gains(parser, help: str) -> None:
    """The ``--velocity-gains P I`` option on ``parser`` (read by :func:`velocity_gains`)."""
    parser.add_argument("--velocity-gains", type=int, nargs=2, default=None, metavar=("P", "I"),
                        help=help)


def velocity_gains(given) -> tuple[int, int] | None:
    """``--velocity-gains P I`` checked: two register values in 0..16383, or None."""
    if given is None:
        return None
    p, i = given
    if not all(0 <= g <= 16383 for g in (p, i)):
        raise InputError("--velocity-gains", f"expected Velocity P and I Gain in 0..16383, got {p} {i}")
    return int(p), int(i)
