"""A minimal XML tree that remembers source line numbers.

``xml.etree`` elements do not record where they came from, and lxml is not
available, so the tree is built directly from :mod:`pyexpat` callbacks.  Every
node keeps its 1-based line so that parse errors (:class:`MapError`) can name
the element and the line.  The typed attribute accessors are the single place
where "required attribute missing" and "not a number" errors are produced.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pyexpat import ErrorString, ExpatError, ParserCreate

from paas.maps.errors import MapError

_MISSING = object()


@dataclass(slots=True, eq=False)
class XmlNode:
    """One XML element: tag, attributes, children, text and source position."""

    tag: str
    attrib: dict[str, str]
    line: int
    source: str
    children: list[XmlNode] = field(default_factory=list)
    text: str = ""

    def find(self, tag: str) -> XmlNode | None:
        """First direct child with this tag, or None."""
        for child in self.children:
            if child.tag == tag:
                return child
        return None

    def findall(self, tag: str) -> list[XmlNode]:
        """All direct children with this tag, in document order."""
        return [child for child in self.children if child.tag == tag]

    def error(self, message: str) -> MapError:
        """A MapError located at this element."""
        return MapError(message, element=self.tag, line=self.line, source=self.source)

    def req_attr(self, name: str) -> str:
        """A required string attribute."""
        value = self.attrib.get(name)
        if value is None:
            raise self.error(f"missing required attribute '{name}'")
        return value

    def opt_attr(self, name: str, default: str | None = None) -> str | None:
        """An optional string attribute."""
        return self.attrib.get(name, default)

    def req_float(self, name: str) -> float:
        """A required finite floating-point attribute."""
        return self._to_float(name, self.req_attr(name))

    def opt_float(self, name: str, default: float | None = 0.0) -> float | None:
        """An optional floating-point attribute (``default`` when absent or empty)."""
        raw = self.attrib.get(name)
        if raw is None or raw.strip() == "":
            return default
        return self._to_float(name, raw)

    def req_int(self, name: str) -> int:
        """A required integer attribute (``"-1"``, ``"3"``; ``"3.0"`` is accepted)."""
        raw = self.req_attr(name)
        try:
            return int(raw)
        except ValueError:
            value = self._to_float(name, raw)
            if value != int(value):
                raise self.error(f"attribute '{name}'={raw!r} is not an integer") from None
            return int(value)

    def _to_float(self, name: str, raw: str) -> float:
        try:
            value = float(raw)
        except ValueError:
            raise self.error(f"attribute '{name}'={raw!r} is not a number") from None
        if not math.isfinite(value):
            raise self.error(f"attribute '{name}'={raw!r} is not finite")
        return value


def parse_xml(data: bytes | str, source: str = "<string>") -> XmlNode:
    """Parse a whole document into :class:`XmlNode` objects.

    Raises :class:`MapError` with the expat line number for malformed XML.
    """
    parser = ParserCreate()
    parser.buffer_text = True
    stack: list[XmlNode] = []
    roots: list[XmlNode] = []

    def start(tag: str, attrib: dict[str, str]) -> None:
        node = XmlNode(tag, attrib, parser.CurrentLineNumber, source)
        if stack:
            stack[-1].children.append(node)
        else:
            roots.append(node)
        stack.append(node)

    def end(_tag: str) -> None:
        stack.pop()

    def chars(text: str) -> None:
        if stack and (stack[-1].text or not text.isspace()):
            stack[-1].text += text

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.CharacterDataHandler = chars
    try:
        parser.Parse(data, True)
    except ExpatError as exc:
        raise MapError(
            f"malformed XML: {ErrorString(exc.code)} (column {exc.offset})",
            element=stack[-1].tag if stack else None,
            line=exc.lineno,
            source=source,
        ) from None
    if not roots:
        raise MapError("empty document", source=source)
    return roots[0]
