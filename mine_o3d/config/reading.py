"""Reading a trajectory YAML file safely: bounded size, depth and alias
expansion, no duplicate keys, ``yaml.safe_load`` semantics (no Python tags).

A scene description is a few kilobytes written by hand, so anything far larger,
deeper or more repetitive than that is refused before it can exhaust memory or
the stack.
"""

from __future__ import annotations

import os
import reprlib
from pathlib import Path
from typing import Any

import yaml

from ..core.errors import ConfigError

# The bundled walk is ~2 KB; 1 MiB leaves room for tens of thousands of control points.
MAX_YAML_BYTES = 1 << 20
# Deepest nesting a config needs is ~5 (objects[i].placement.station[0]); 64 stays far below the stack limit.
MAX_YAML_DEPTH = 64
# Nodes after alias expansion; a config has hundreds, an alias bomb has billions.
MAX_YAML_NODES = 200_000
# Longest quotation of user input in any error message, characters.
MAX_QUOTE_CHARS = 60

def _quoter() -> reprlib.Repr:
    """A Repr that abbreviates containers and long strings (built per call: no shared state)."""
    q = reprlib.Repr()
    q.maxlevel, q.maxlist, q.maxdict, q.maxstring, q.maxother = 2, 4, 4, 40, 40
    return q


def quote(value: Any) -> str:
    """A short, bounded repr of user input for error messages (never the whole input)."""
    r = _quoter().repr(value)
    return r if len(r) <= MAX_QUOTE_CHARS else r[: MAX_QUOTE_CHARS - 3] + "..."


class _Refused(yaml.YAMLError):
    """A document the bounded loader will not build; the message starts with ``line[:column]:``."""


class _BoundedLoader(yaml.SafeLoader):
    """SafeLoader that refuses deep nesting, duplicate keys and alias bombs."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent, index):  # noqa: ANN001 - PyYAML's signature
        self._depth += 1
        if self._depth > MAX_YAML_DEPTH:
            mark = self.peek_event().start_mark
            raise _Refused(f"{mark.line + 1}:{mark.column + 1}: nesting deeper than {MAX_YAML_DEPTH} levels; a config "
                           "needs fewer than 10, flatten it")
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node, deep=False):  # noqa: ANN001 - PyYAML's signature
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            line = key_node.start_mark.line + 1
            if isinstance(key, (str, int, float, bool)) and key in seen:
                raise _Refused(f"{line}: duplicate key {quote(key)} (first at line {seen[key]}); keep one of them")
            if isinstance(key, (str, int, float, bool)):
                seen[key] = line
        return super().construct_mapping(node, deep=deep)


def expanded_size(node: yaml.Node, memo: dict[int, int] | None = None) -> int:
    """Number of nodes the document would have with every alias expanded,
    computed without expanding (aliases share their node)."""
    memo = {} if memo is None else memo
    if id(node) in memo:
        return memo[id(node)]
    memo[id(node)] = 1  # a node reached again while being counted is a recursive alias: count it once
    if isinstance(node, yaml.SequenceNode):
        n = 1 + sum(expanded_size(c, memo) for c in node.value)
    elif isinstance(node, yaml.MappingNode):
        n = 1 + sum(expanded_size(k, memo) + expanded_size(v, memo) for k, v in node.value)
    else:
        n = 1
    memo[id(node)] = min(n, MAX_YAML_NODES + 1)
    return memo[id(node)]


def read_yaml(path: Path) -> Any:
    """The data of the YAML file at ``path``; every failure is a one-line ConfigError."""
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"{p}: is a directory; pass --trajectory pointing at a YAML file (e.g. "
                          "trajectories/tunnel.yaml)")
    if not p.exists():
        raise ConfigError(f"{p}: no such file; pass --trajectory pointing at a YAML file (e.g. "
                          "trajectories/tunnel.yaml)")
    if not p.is_file():  # a FIFO, socket or device would block or never end
        raise ConfigError(f"{p}: not a regular file; pass --trajectory pointing at a YAML file (e.g. "
                          "trajectories/tunnel.yaml)")
    try:
        with open(p, "rb") as fh:  # at most one byte past the limit, whatever stat said or the file became
            data = fh.read(MAX_YAML_BYTES + 1)
            size = max(os.fstat(fh.fileno()).st_size, len(data))
        if len(data) > MAX_YAML_BYTES:
            raise ConfigError(f"{p}: {size} bytes is larger than a trajectory file may be ({MAX_YAML_BYTES} bytes); "
                              "describe the scene in a smaller file")
        text = data.decode("utf-8")
    except PermissionError:
        raise ConfigError(f"{p}: permission denied; make the file readable (chmod a+r) or copy it") from None
    except UnicodeDecodeError as err:
        raise ConfigError(f"{p}: not a UTF-8 text file (byte {err.start}); save it as UTF-8 YAML") from None
    except OSError as err:
        raise ConfigError(f"{p}: cannot be read ({err.strerror}); pass a readable YAML file") from None
    return _parse(p, text)


def _parse(p: Path, text: str) -> Any:
    loader = None
    try:
        loader = _BoundedLoader(text)  # the reader refuses non-printable characters here
        node = loader.get_single_node()
        if node is None:
            return None
        if expanded_size(node) > MAX_YAML_NODES:
            raise ConfigError(f"{p}: the YAML expands to more than {MAX_YAML_NODES} nodes through its aliases (&/*); "
                              "write the values out instead")
        return loader.construct_document(node)
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark
        where = f":{mark.line + 1}:{mark.column + 1}" if mark is not None else ""
        problem = err.problem or str(err).splitlines()[0]
        raise ConfigError(f"{p}{where}: YAML syntax error: {quote_text(problem)}") from None
    except _Refused as err:
        raise ConfigError(f"{p}:{err}") from None
    except yaml.YAMLError as err:
        first = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ConfigError(f"{p}: YAML error: {quote_text(first)}") from None
    finally:
        if loader is not None:
            loader.dispose()


def quote_text(text: str, limit: int = 200) -> str:
    """``text`` cut to ``limit`` characters (PyYAML messages may quote input)."""
    return text if len(text) <= limit else text[: limit - 3] + "..."
