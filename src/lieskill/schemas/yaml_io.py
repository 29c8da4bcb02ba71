"""Reading user YAML with bounded resources: size, alias expansion, nesting depth.

``yaml.safe_load`` never runs code, but it is not bounded: a "billion laughs"
document of a few hundred bytes (nine anchors, each a list of nine aliases of the
previous one) composes into a handful of shared nodes, yet everything that walks
the result — validation, error messages, hashing — sees 9⁹ ≈ 4·10⁸ values.
:func:`load_yaml` therefore composes the document first (composition is linear
in the text: one node per event, aliases are shared references), counts the
nodes the aliases expand it to and its depth, and refuses the document before
anything is constructed when aliases add more than :data:`MAX_ALIAS_EXPANSION`
nodes, when an alias refers to a node containing it, or when it nests deeper than
:data:`MAX_DEPTH`. :func:`read_yaml` adds a file size bound
(:data:`MAX_YAML_BYTES`), refuses non-regular files (a FIFO would block) and
text that is not UTF-8.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import Any

import yaml
from yaml.nodes import MappingNode, Node, SequenceNode

from lieskill.errors import ConfigError

__all__ = ["MAX_ALIAS_EXPANSION", "MAX_DEPTH", "MAX_YAML_BYTES", "load_yaml", "read_yaml"]

#: Largest YAML file read (a workspace config is a few kilobytes).
MAX_YAML_BYTES = 1 << 20
#: Most nodes that aliases may add to a document beyond the nodes written out.
MAX_ALIAS_EXPANSION = 10_000
#: Deepest nesting of mappings and sequences accepted.
MAX_DEPTH = 64


def _children(node: Node) -> list[Node]:
    if isinstance(node, SequenceNode):
        return list(node.value)
    if isinstance(node, MappingNode):
        return [part for pair in node.value for part in pair]
    return []


def _check_expansion(root: Node, written: int, where: str) -> None:
    """Refuse a composed document whose aliases expand it too far, recurse or nest too deep.

    Iterative post-order walk over the node graph: the size (nodes with every
    alias expanded) and height of each node are memoised, so a shared subtree is
    counted once per use without being walked again.
    """
    limit = written + MAX_ALIAS_EXPANSION
    size: dict[int, tuple[int, int]] = {}  # id → (expanded nodes, height)
    open_nodes: set[int] = set()  # the ancestors of the node being walked
    stack: list[tuple[Node, bool]] = [(root, False)]
    while stack:
        node, done = stack.pop()
        key = id(node)
        if done:
            open_nodes.discard(key)
            kids = [size[id(c)] for c in _children(node)]
            total = 1 + sum(k[0] for k in kids)
            height = 1 + max((k[1] for k in kids), default=0)
            if total > limit:
                raise ConfigError(
                    f"{where}: YAML aliases expand the document to more than {limit} nodes "
                    f"({written} written, at most {MAX_ALIAS_EXPANSION} may be added by "
                    "aliases); write the repeated parts out or nest fewer aliases"
                )
            if height > MAX_DEPTH:
                raise ConfigError(f"{where}: YAML nested more than {MAX_DEPTH} levels deep")
            size[key] = (total, height)
            continue
        if key in size:
            continue
        if key in open_nodes:
            raise ConfigError(f"{where}: a YAML alias refers to a node that contains it (a cycle)")
        open_nodes.add(key)
        stack.append((node, True))
        stack.extend((c, False) for c in _children(node) if id(c) not in size)


class _CountingLoader(yaml.SafeLoader):
    """A safe loader that counts the nodes it composes (aliases are not nodes)."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self.nodes_written = 0

    def compose_node(self, parent: Node | None, index: Any) -> Node:
        if not self.check_event(yaml.AliasEvent):
            self.nodes_written += 1
        node: Node = super().compose_node(parent, index)
        return node


def load_yaml(text: str, where: str) -> Any:
    """Parse one YAML document safely and within bounds.

    Args:
        text: The YAML text.
        where: Name of the source used in error messages (a file path).

    Returns:
        The constructed data (``None`` for an empty document).

    Raises:
        ConfigError: Syntax error, an unsupported tag, aliases expanding the
            document beyond :data:`MAX_ALIAS_EXPANSION` extra nodes, a recursive
            alias, nesting beyond :data:`MAX_DEPTH`, or a value Python cannot hold.
    """
    try:
        loader = _CountingLoader(text)
    except yaml.YAMLError as exc:  # the reader checks the characters at once
        raise ConfigError(f"{where}: not valid YAML ({str(exc).splitlines()[0]})") from None
    try:
        root = loader.get_single_node()
        if root is None:
            return None
        _check_expansion(root, loader.nodes_written, where)
        return loader.construct_document(root)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{where}: not valid YAML ({str(exc).splitlines()[0]})") from None
    except RecursionError:
        raise ConfigError(f"{where}: YAML nested more than {MAX_DEPTH} levels deep") from None
    except (ValueError, OverflowError) as exc:  # e.g. an integer literal of 10⁵ digits
        raise ConfigError(f"{where}: a YAML value cannot be read ({exc})") from None
    finally:
        loader.dispose()


def read_yaml(path: Path, what: str = "YAML file") -> Any:
    """Read and parse a YAML file with the bounds of :func:`load_yaml` and a size bound.

    Args:
        path: The file.
        what: What the file is, for messages (``"workspace config"``).

    Returns:
        The constructed data.

    Raises:
        ConfigError: The file is missing or unreadable (names the OS reason), not a
            regular file, larger than :data:`MAX_YAML_BYTES`, not UTF-8 text, or
            fails :func:`load_yaml`.
    """
    path = Path(path)
    try:
        st = os.stat(path)
        if not stat.S_ISREG(st.st_mode):
            raise ConfigError(f"{path}: the {what} is not a regular file")
        if st.st_size > MAX_YAML_BYTES:
            raise ConfigError(
                f"{path}: the {what} is {st.st_size} bytes, more than the {MAX_YAML_BYTES} "
                "accepted; is it really a YAML file?"
            )
        with path.open("rb") as fh:
            data = fh.read(MAX_YAML_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the {what} ({exc.strerror})") from None
    if len(data) > MAX_YAML_BYTES:
        raise ConfigError(f"{path}: the {what} is larger than {MAX_YAML_BYTES} bytes")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{path}: the {what} is not UTF-8 text (byte {exc.start} is 0x{data[exc.start]:02x}); "
            "is it a binary file?"
        ) from None
    return load_yaml(text, str(path))
