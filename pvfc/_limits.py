"""Bounds on what a file a user hands pvfc can make it do: size caps, a bounded YAML loader.

Files a user hands pvfc (scenarios, ``--set`` values, URDFs and meshes, and later
demonstrations and fitted fields) are possibly hostile. The rules kept here:

- a file is read with a size cap (:func:`read_capped`), never whole and unchecked;
- YAML is parsed by :func:`load_yaml`: PyYAML's safe loader (no object tags), with the number
  of aliases, the size of the document *after* alias expansion and its nesting depth bounded,
  so a kilobyte "billion laughs" alias bomb is refused in milliseconds instead of expanding to
  gigabytes; a recursive alias (``&a [*a]``) is refused;
- text must decode as UTF-8 (a byte-order mark is accepted);
- NumPy files are read with ``allow_pickle=False`` (:func:`load_npz`);
- a value quoted in an error message is cut to :data:`MESSAGE_VALUE_CHARS` characters
  (:func:`short`).

Every refusal is a :class:`~pvfc.exceptions.ConfigError` (one line, exit 2 from the CLI).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from pvfc.exceptions import ConfigError

#: largest scenario file read [bytes]; the bundled ones are < 2 KB
MAX_SCENARIO_BYTES = 1 << 20
#: largest ``--set``/``--grid`` value [characters]
MAX_VALUE_CHARS = 100_000
#: most aliases (``*name``) one YAML document may use
MAX_ALIASES = 100
#: most nodes (scalars, sequences, mappings) a YAML document may hold after alias expansion
MAX_NODES = 200_000
#: deepest nesting of sequences and mappings
MAX_DEPTH = 64
#: characters of a value quoted in an error message
MESSAGE_VALUE_CHARS = 80


def short(value: Any, limit: int = MESSAGE_VALUE_CHARS) -> str:
    """``repr(value)`` cut to ``limit`` characters (with the full length) for messages."""
    try:
        text = repr(value)
    except Exception:  # a repr that fails is not worth a traceback
        text = f"<{type(value).__name__}>"
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... ({len(text)} characters)"


def read_capped(path: str | os.PathLike[str], cap: int, what: str) -> bytes:
    """Read at most ``cap`` bytes of a regular file; ConfigError if it is larger or unreadable.

    Args:
        path: the file.
        cap: the largest size accepted [bytes].
        what: what the file is, for the message ("scenario file").
    """
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            if not os.path.isfile(p):
                raise ConfigError(f"{p}: {what} is not a regular file")
            data = fh.read(cap + 1)
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read the {what} ({exc.strerror or exc})") from None
    if len(data) > cap:
        raise ConfigError(f"{p}: the {what} is larger than {cap} bytes; pvfc refuses it "
                          "(a scenario is a few kilobytes)")
    return data


def decode_text(data: bytes, source: str) -> str:
    """Decode UTF-8 (optional BOM) text; ConfigError naming the first bad byte otherwise."""
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        utf16 = data[:2] in (b"\xff\xfe", b"\xfe\xff")
        hint = " (it looks like UTF-16: save it as UTF-8)" if utf16 else ""
        raise ConfigError(f"{source}: not UTF-8 text: byte 0x{data[exc.start]:02x} at offset "
                          f"{exc.start}{hint}") from None


class _BoundedLoader(yaml.SafeLoader):
    """SafeLoader that counts aliases and nesting while composing the node graph."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._aliases = 0
        self._depth = 0

    def compose_node(self, parent, index):  # noqa: D102 - PyYAML's hook
        if self.check_event(yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_ALIASES:
                mark = self.peek_event().start_mark
                raise ConfigError(f"more than {MAX_ALIASES} YAML aliases (*name) (line "
                                  f"{mark.line + 1}); pvfc refuses such a document")
        self._depth += 1
        if self._depth > MAX_DEPTH:
            mark = self.peek_event().start_mark
            raise ConfigError(f"YAML nested deeper than {MAX_DEPTH} levels (line "
                              f"{mark.line + 1})")
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


    def construct_mapping(self, node, deep=False):  # noqa: D102 - PyYAML's hook
        if isinstance(node, yaml.MappingNode):  # a key given twice: refused, not "last wins"
            seen: dict[Any, Any] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue  # `<<: *base` keys may be overridden, that is what merging is
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.setdefault(key, key_node.start_mark)
                except TypeError:  # an unhashable key: PyYAML's own error follows
                    continue
                if first is not key_node.start_mark:
                    raise ConfigError(
                        f"the key {short(key, 80)} appears twice in one mapping (lines "
                        f"{first.line + 1} and {key_node.start_mark.line + 1}); YAML would "
                        "keep the last silently: remove one")
        return super().construct_mapping(node, deep=deep)


def _no_binary(loader: _BoundedLoader, node: yaml.Node) -> Any:
    raise ConfigError(f"a !!binary value (line {node.start_mark.line + 1}): a scenario holds "
                      "text and numbers only")


_BoundedLoader.add_constructor("tag:yaml.org,2002:binary", _no_binary)


def _expanded_size(root: yaml.Node) -> int:
    """Number of nodes of the document with every alias expanded (ConfigError past the cap).

    Shared nodes (aliases) are counted once per use; sizes are memoised per node, so this
    takes time linear in the number of distinct nodes. A node that contains itself is refused.
    """
    sizes: dict[int, int] = {}
    # iterative post-order walk (the graph may be deep)
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    on_path: set[int] = set()
    while stack:
        node, done = stack.pop()
        key = id(node)
        if done:
            on_path.discard(key)
            total = 1
            for child in _children(node):
                total += sizes[id(child)]
            sizes[key] = min(total, MAX_NODES + 1)
            if total > MAX_NODES:
                raise ConfigError(f"the YAML document expands to more than {MAX_NODES} values "
                                  "(anchors and aliases used as a bomb?); pvfc refuses it")
            continue
        if key in sizes:
            continue
        if key in on_path:
            raise ConfigError("the YAML document contains itself (a recursive alias); pvfc "
                              "refuses it")
        on_path.add(key)
        stack.append((node, True))
        for child in _children(node):
            if id(child) in on_path:
                raise ConfigError("the YAML document contains itself (a recursive alias); "
                                  "pvfc refuses it")
            if id(child) not in sizes:
                stack.append((child, False))
    return sizes[id(root)]


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return []


def load_yaml(text: str, source: str = "") -> Any:
    """Parse one YAML document with the bounds of this module.

    Args:
        text: the YAML text.
        source: file name or option for messages.

    Returns:
        The parsed value (``None`` for an empty document).

    Raises:
        ConfigError: too many aliases, too deep, too large after expansion, recursive, an
            integer with too many digits, or malformed YAML (with line and column).
        yaml.YAMLError: never; malformed YAML is reported as ConfigError.
    """
    where = f"{source}: " if source else ""
    loader = None
    try:
        loader = _BoundedLoader(text)  # the reader refuses control characters here
        node = loader.get_single_node()
        if node is None:
            return None
        _expanded_size(node)
        return loader.construct_document(node)
    except ConfigError as exc:
        raise ConfigError(f"{where}{exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{where}malformed YAML{at}: {problem}") from None
    except (ValueError, OverflowError, RecursionError, TypeError) as exc:
        # e.g. an integer of more than 4300 digits (Python's int_max_str_digits)
        raise ConfigError(f"{where}a YAML value cannot be read: "
                          f"{short(str(exc), 200)}") from None
    finally:
        if loader is not None:
            loader.dispose()


def load_npz(path: str | os.PathLike[str], cap: int, what: str) -> dict[str, Any]:
    """Load a ``.npz``/``.npy`` file of at most ``cap`` bytes with ``allow_pickle=False``.

    For the files a user hands pvfc (demonstrations, fitted fields): no pickle is ever
    unpickled, and a file over the cap is refused before it is read.

    Raises:
        ConfigError: missing, too large, not a NumPy file, or holding Python objects.
    """
    p = Path(path)
    try:
        size = p.stat().st_size
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read the {what} ({exc.strerror or exc})") from None
    if not p.is_file() or size > cap:
        raise ConfigError(f"{p}: the {what} is not a regular file of at most {cap} bytes")
    try:
        data = np.load(p, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        raise ConfigError(f"{p}: not a NumPy file pvfc can read without pickles "
                          f"({short(str(exc), 200)})") from None
    if isinstance(data, np.ndarray):  # a .npy file
        return {"arr_0": data}
    try:
        return {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError) as exc:
        raise ConfigError(f"{p}: not a NumPy file pvfc can read without pickles "
                          f"({short(str(exc), 200)})") from None
    finally:
        data.close()
