"""Exceptions raised by the map library.

A malformed map must fail loudly and point at the offending XML, so every
:class:`MapError` carries the element tag and the 1-based source line.
"""

from __future__ import annotations


class MapError(ValueError):
    """An OpenDRIVE file could not be read: bad XML, a missing or malformed
    attribute, or an element the library does not understand.

    ``str(err)`` reads ``"<source>:<line>: <element>: <message>"`` so that the
    problem can be found in the file directly.
    """

    def __init__(
        self,
        message: str,
        *,
        element: str | None = None,
        line: int | None = None,
        source: str | None = None,
    ) -> None:
        self.message = message
        self.element = element
        self.line = line
        self.source = source
        where = ":".join(str(p) for p in (source, line) if p is not None)
        what = f"<{element}>" if element else ""
        super().__init__(": ".join(p for p in (where, what, message) if p))


class RoutingError(RuntimeError):
    """No route exists between the requested start and goal on the lane graph."""
