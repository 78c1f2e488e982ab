"""The one error every package area shares: a name that is not one of the known ones.

It lives in the lowest room that raises it (the arm's joints, actuators and faults); the
other areas re-export it from their own ``errors`` module, and the command line turns it
into one line like every package error.
"""

from __future__ import annotations

from typing import Iterable


class UnknownNameError(ValueError):
    """A name (board, method, joint, fault, camera, ...) that is not one of the known ones.

    Attributes:
        kind: What was named, e.g. ``"board"``.
        name: The name given.
        valid: The known names, sorted.
    """

    def __init__(self, kind: str, name: object, valid: Iterable[str], plural: str | None = None) -> None:
        self.kind = kind
        self.name = name
        self.valid = sorted(str(v) for v in valid)
        plural = plural or (f"{kind[:-1]}ies" if kind.endswith("y") else f"{kind}s")
        super().__init__(f"Unknown {kind} {name!r}. Valid {plural}: {', '.join(self.valid)}.")
