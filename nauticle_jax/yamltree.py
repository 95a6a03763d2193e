"""A YAML reader for scene files: keeps repeated keys, keeps every value as text, remembers lines.

Scene files repeat keys on purpose (several ``grid:`` blocks under ``particle_system``) and
every scalar is SFL text (``cell_size: csize|csize``), so PyYAML's usual dict and type
conversion are both wrong here. :func:`read` returns a small tree of :class:`YMap`,
:class:`YSeq` and :class:`YScalar` nodes, each knowing its line in the file.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import yaml

from .errors import CaseError


@dataclass
class YNode:
    """Base: ``line`` and ``column`` are 1-based positions in the file."""

    line: int
    column: int


@dataclass
class YScalar(YNode):
    """A scalar, always kept as the text the user wrote (None for an empty value)."""

    text: str | None = None


@dataclass
class YSeq(YNode):
    """A sequence."""

    items: list[YNode] = field(default_factory=list)


@dataclass
class YMap(YNode):
    """A mapping that keeps repeated keys, in file order."""

    items: list[tuple[str, YNode]] = field(default_factory=list)

    def keys(self) -> list[str]:
        """All keys in order, repeats included."""
        return [k for k, _ in self.items]

    def get_all(self, key: str) -> list[YNode]:
        """Every value stored under ``key`` (repeated keys give several)."""
        return [v for k, v in self.items if k == key]

    def get(self, key: str) -> YNode | None:
        """The value under ``key`` (the first, if repeated), or None."""
        for k, v in self.items:
            if k == key:
                return v
        return None


def kind_name(node: YNode | None) -> str:
    """ "a mapping", "a list", "a value" or "nothing" (for messages)."""
    return {YMap: "a mapping", YSeq: "a list", YScalar: "a value"}.get(type(node), "nothing")


def _convert(node: yaml.Node) -> YNode:
    line, col = node.start_mark.line + 1, node.start_mark.column + 1
    if isinstance(node, yaml.ScalarNode):
        text = node.value
        if node.tag == "tag:yaml.org,2002:null" or (text == "" and node.style is None):
            text = None
        return YScalar(line, col, text)
    if isinstance(node, yaml.SequenceNode):
        return YSeq(line, col, [_convert(n) for n in node.value])
    if isinstance(node, yaml.MappingNode):
        items = []
        for key_node, value_node in node.value:
            if not isinstance(key_node, yaml.ScalarNode):
                raise CaseError("a key must be a plain name", line=key_node.start_mark.line + 1)
            items.append((key_node.value, _convert(value_node)))
        return YMap(line, col, items)
    raise CaseError(f"unsupported YAML node {type(node).__name__}", line=line)


class _Loader(yaml.SafeLoader):
    """SafeLoader without implicit type resolution: every scalar is text."""


_Loader.yaml_implicit_resolvers = {}


def loads(text: str, source: str = "<string>") -> YNode:
    """Parse YAML text into a :class:`YNode` tree (an empty document gives an empty YMap)."""
    try:
        node = yaml.compose(text, Loader=_Loader)
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark
        line = mark.line + 1 if mark else None
        problem = str(err.problem)
        where = f" (column {mark.column + 1})" if mark else ""
        hint: str | None
        if "'\\t'" in problem or "\t" in problem:
            hint = "YAML does not allow tabs for indentation: indent with spaces"
        elif "expected <block end>" in problem or "not allowed here" in problem:
            hint = (
                "check the indentation of this line and the lines above it: the keys of one "
                "mapping line up, and so do the '- ' items of one list (they cannot be mixed "
                "at the same level)"
            )
        else:
            hint = err.context if err.context else None
        raise CaseError(
            f"not valid YAML: {problem}{where}", file=source, line=line, hint=hint
        ) from None
    except yaml.YAMLError as err:
        raise CaseError(f"not valid YAML: {err}", file=source) from None
    if node is None:
        return YMap(1, 1, [])
    return _convert(node)


def read(path: str | Path) -> tuple[str, YNode]:
    """Read a scene file: its text and its :class:`YNode` tree."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise CaseError(f"scene file '{path}' does not exist") from None
    except IsADirectoryError:
        raise CaseError(f"'{path}' is a directory, not a scene file") from None
    except UnicodeDecodeError:
        raise CaseError(f"scene file '{path}' is not text (UTF-8)") from None
    return text, loads(text, str(path))
