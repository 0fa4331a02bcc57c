"""Safe reading of a URDF file into a small element tree that remembers line numbers.

The standard library's expat parser is used directly (docs/urdf.md says why): a document type
declaration (``<!DOCTYPE``, which is where entities are declared) is refused at its line before
anything is expanded, no external entity or DTD is ever fetched, and files over
:data:`MAX_BYTES` are refused before parsing.  Every error is a one-line
:class:`~usmc.errors.ModelError` ``FILE: line N: what is wrong``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from xml.parsers import expat

from usmc.errors import ModelError

#: Largest URDF read (bytes).  A URDF without embedded meshes is a few hundred kB at most.
MAX_BYTES = 2_000_000
#: Deepest element nesting accepted (a URDF nests four or five levels).
MAX_DEPTH = 64


@dataclass
class Element:
    """One XML element: tag, attributes, children in document order, its line and its text."""

    tag: str
    attrs: dict
    line: int
    children: list["Element"] = field(default_factory=list)
    text: str = ""

    def all(self, tag: str) -> list["Element"]:
        """The direct children with this tag, in document order."""
        return [c for c in self.children if c.tag == tag]

    def first(self, tag: str) -> "Element | None":
        """The first direct child with this tag, or None."""
        for c in self.children:
            if c.tag == tag:
                return c
        return None


class _Refused(Exception):
    def __init__(self, message: str):
        self.message = message


def read_urdf_xml(path) -> tuple[Element, str]:
    """Parse the URDF at ``path``; returns the ``<robot>`` element and the label used in errors.

    Raises
    ------
    ModelError
        For an unreadable, oversized or non-UTF-8 file, malformed XML, a DOCTYPE or entity
        declaration, and a root element that is not ``<robot>``.
    """
    path = Path(path)
    label = str(path)
    try:
        size = path.stat().st_size
    except OSError as err:
        raise ModelError(f"{label}: cannot read URDF file ({err.strerror})") from None
    if size > MAX_BYTES:
        raise ModelError(
            f"{label}: file is {size / 1e6:.1f} MB (expected at most {MAX_BYTES / 1e6:g} MB: meshes are not read, "
            "a URDF's kinematics and inertials are far smaller)"
        )
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise ModelError(f"{label}: cannot read URDF file ({err.strerror})") from None
    return parse_urdf_bytes(raw, label), label


def parse_urdf_bytes(raw: bytes, label: str) -> Element:
    """Parse URDF text (see :func:`read_urdf_xml`)."""
    try:
        raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ModelError(f"{label}: not UTF-8 text (byte {err.start}; expected a UTF-8 URDF file)") from None
    parser = expat.ParserCreate(encoding="utf-8")
    parser.SetParamEntityParsing(expat.XML_PARAM_ENTITY_PARSING_NEVER)
    stack: list[Element] = []
    roots: list[Element] = []

    def refuse_doctype(name, *_):
        raise _Refused(
            f"line {parser.CurrentLineNumber}: a DOCTYPE declaration is not accepted "
            "(entities and external DTDs are refused; expected plain URDF XML)"
        )

    def refuse_entity(name, *_):
        raise _Refused(f"line {parser.CurrentLineNumber}: entity declaration {name!r} is not accepted")

    def refuse_external(*_):
        raise _Refused(f"line {parser.CurrentLineNumber}: external entity reference is not accepted")

    def start(tag, attrs):
        if len(stack) >= MAX_DEPTH:
            raise _Refused(f"line {parser.CurrentLineNumber}: elements nest deeper than {MAX_DEPTH} levels")
        el = Element(tag, dict(attrs), parser.CurrentLineNumber)
        (stack[-1].children if stack else roots).append(el)
        stack.append(el)

    def end(tag):
        stack.pop()

    def chars(data):
        if stack:
            stack[-1].text += data

    parser.StartDoctypeDeclHandler = refuse_doctype
    parser.EntityDeclHandler = refuse_entity
    parser.ExternalEntityRefHandler = refuse_external
    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.CharacterDataHandler = chars
    try:
        parser.Parse(raw, True)
    except _Refused as err:
        raise ModelError(f"{label}: {err.message}") from None
    except expat.ExpatError as err:
        raise ModelError(f"{label}: line {err.lineno}: malformed XML ({expat.ErrorString(err.code)})") from None
    root = roots[0]
    if root.tag != "robot":
        raise ModelError(f"{label}: line {root.line}: root element is <{root.tag}> (expected <robot>)")
    return root
