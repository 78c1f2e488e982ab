"""Exceptions raised by the meshcat viewer."""

from __future__ import annotations

from twin.errors import TwinError


class ViewerError(TwinError, ValueError):
    """A meshcat server that cannot be started, reached, or addressed as given."""
