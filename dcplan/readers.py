"""Reading input files: text, JSON and YAML, with bounds, so no file makes a reader crash or hog memory.

Every YAML and JSON reader of the package goes through here (scenes, planner presets, sweep specs,
path and problem files, model and sweep headers). A bad file raises :class:`FileFormatError`,
whose ``detail`` is one line without the file name; each caller adds the file and raises its own
error type. ``OSError`` (missing file, folder, permissions) is left to the caller.

The YAML loader is PyYAML's safe loader with three changes:

- ``1e-3`` is a number (YAML 1.2's float; PyYAML's YAML 1.1 resolver reads it as a string);
- a key given twice in one mapping is an error naming the key and both lines;
- aliases are bounded: a document whose aliases expand to more than :data:`MAX_YAML_EXPANDED`
  characters (a billion-laughs bomb), or that refers to itself, is refused before it is built.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import yaml

#: Largest YAML file read, bytes. The shipped files are under 20 kB (a 60-obstacle scene is 17 kB);
#: 2 MiB holds a scene of ~7,000 obstacles, while PyYAML's pure-Python node tree of it stays far
#: under 1 GB.
MAX_YAML_BYTES = 2 * 1024 * 1024
#: Largest JSON file read, bytes. A path of 100,000 waypoints at 42 DoF is ~80 MB of JSON; its
#: Python lists take ~2x the text, so a file at the bound stays well under 1 GB.
MAX_JSON_BYTES = 256 * 1024 * 1024
#: Deepest nesting of lists and mappings accepted in YAML or JSON. The formats nest 4 levels at
#: most; a deep document would overflow Python's recursion (RecursionError) in the reader or later.
MAX_DEPTH = 64
#: Most characters a YAML document may expand to through its aliases (text of every scalar plus one
#: per node, counted as if each alias were written out): 8 times the file bound.
MAX_YAML_EXPANDED = 8 * MAX_YAML_BYTES


class FileFormatError(ValueError):
    """A file's content is not what the reader accepts; ``detail`` is one line, without the file."""

    def __init__(self, detail: str) -> None:
        self.detail = detail
        super().__init__(detail)


def read_text(path: str | Path, limit: int, what: str = "text") -> str:
    """UTF-8 text of ``path`` (a BOM is dropped); FileFormatError if it is larger than ``limit``
    bytes, binary or not UTF-8, or empty. ``what`` names the expected content in the message."""
    path = Path(path)
    size = path.stat().st_size
    if size > limit:
        raise FileFormatError(f"file is {size:,} bytes, more than the {limit:,} accepted for a {what} file")
    data = path.read_bytes()[: limit + 1]
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise FileFormatError(
            f"not a {what} file: byte 0x{data[exc.start]:02x} at offset {exc.start} is not UTF-8 text (a binary file?)"
        ) from None
    if not text.strip():
        raise FileFormatError(f"empty file; expected a {what} file")
    return text


# --------------------------------------------------------------------------- JSON


def parse_json(text: str) -> Any:
    """``json.loads(text)`` with one-line errors and nesting bounded by :data:`MAX_DEPTH`."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FileFormatError(f"not valid JSON ({exc})") from None
    except RecursionError:
        raise FileFormatError(f"not valid JSON (nested deeper than {MAX_DEPTH} levels)") from None
    _check_depth(data)
    return data


def load_json(path: str | Path, what: str = "JSON") -> Any:
    """Parsed JSON of ``path`` (see :func:`read_text` and :func:`parse_json`)."""
    return parse_json(read_text(path, MAX_JSON_BYTES, what))


def _check_depth(data: Any) -> None:
    """FileFormatError if lists and dicts in ``data`` nest deeper than :data:`MAX_DEPTH`."""
    stack = [(data, 1)]
    while stack:
        obj, depth = stack.pop()
        if isinstance(obj, (list, dict)):
            if depth > MAX_DEPTH:
                raise FileFormatError(f"not valid JSON (nested deeper than {MAX_DEPTH} levels)")
            stack.extend((v, depth + 1) for v in (obj.values() if isinstance(obj, dict) else obj))


# --------------------------------------------------------------------------- YAML

#: YAML 1.1's float forms (PyYAML's) plus YAML 1.2's exponent without a dot (``1e-3``, ``2E5``).
_FLOAT = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |[-+]?\.[0-9][0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?[0-9][0-9_]*(?::[0-5]?[0-9])+\.[0-9_]*
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)
_FLOAT_TAG = "tag:yaml.org,2002:float"


class _Loader(yaml.SafeLoader):
    """PyYAML's SafeLoader with 1.2 floats, duplicate keys refused and bounded nesting and aliases."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise yaml.composer.ComposerError(
                    None, None, f"nested deeper than {MAX_DEPTH} levels", self.peek_event().start_mark
                )
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def get_single_data(self) -> Any:
        node = self.get_single_node()
        if node is None:
            return None
        _check_expansion(node)
        return self.construct_document(node)

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:  # an unhashable key: the base class reports it
                    continue
                if first is not None:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"duplicate key {key!r}", key_node.start_mark, f"first given on line {first}"
                    )
                seen[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep=deep)


_Loader.yaml_implicit_resolvers = {
    ch: [r for r in resolvers if r[0] != _FLOAT_TAG] for ch, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_Loader.add_implicit_resolver(_FLOAT_TAG, _FLOAT, list("-+0123456789."))


def _check_expansion(root: Any) -> None:
    """FileFormatError if the node graph refers to itself or expands past :data:`MAX_YAML_EXPANDED`."""
    size: dict[int, int] = {}
    active: set[int] = set()
    stack: list[tuple[Any, bool]] = [(root, False)]
    while stack:
        node, done = stack.pop()
        key = id(node)
        if done:
            active.discard(key)
            children = _children(node)
            total = 1 + sum(size[id(c)] for c in children) if children else 1 + len(str(node.value))
            if total > MAX_YAML_EXPANDED:
                raise FileFormatError(
                    f"not accepted YAML (its aliases expand to more than {MAX_YAML_EXPANDED:,} characters, "
                    f"line {node.start_mark.line + 1})"
                )
            size[key] = total
            continue
        if key in size:
            continue
        if key in active:
            raise FileFormatError(f"not accepted YAML (an alias refers to itself, line {node.start_mark.line + 1})")
        active.add(key)
        stack.append((node, True))
        stack.extend((c, False) for c in _children(node) if id(c) not in size)


def _children(node: Any) -> list[Any]:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return []


def _yaml_message(exc: yaml.YAMLError) -> str:
    """One line for a PyYAML error: the problem and where (PyYAML's own text spans several lines)."""
    if isinstance(exc, yaml.MarkedYAMLError):
        mark = exc.problem_mark or exc.context_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        context = f"{exc.context}: " if exc.context else ""
        note = f"; {exc.note}" if exc.note else ""
        return " ".join(f"{context}{exc.problem}{where}{note}".split())
    return " ".join(str(exc).split())


def parse_yaml(text: str) -> Any:
    """The one YAML document in ``text`` through the package's safe loader (see the module doc)."""
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506  (_Loader is a SafeLoader)
    except yaml.YAMLError as exc:
        raise FileFormatError(f"not valid YAML ({_yaml_message(exc)})") from None
    except RecursionError:  # pragma: no cover - compose_node bounds the depth first
        raise FileFormatError(f"not valid YAML (nested deeper than {MAX_DEPTH} levels)") from None


def load_yaml(path: str | Path, what: str = "YAML") -> Any:
    """Parsed YAML of ``path`` (see :func:`read_text` and :func:`parse_yaml`)."""
    return parse_yaml(read_text(path, MAX_YAML_BYTES, what))
