"""Parse YAML that a user wrote, refusing the constructs that silently drop a value.

PyYAML's ``safe_load`` keeps the last of two equal keys in a mapping: a config with
``watchdog: {i_max_a: 1.0}`` and a second ``watchdog:`` block further down runs with the
second block alone, and nothing says so. :class:`StrictLoader` refuses any mapping, at any
depth, that holds a key twice, naming the key by its dotted path and both lines.

Merge keys (``<<: *anchor``) are refused as well. Their rule is that a key written beside
the merge silently wins over the merged one, the very override this module exists to
catch, and a config has no use for them: every section is small and every key is checked
against the schema. Anchors and aliases as plain values (``k2: *gain``) stay allowed;
they cannot hide a key.
"""

from __future__ import annotations

import io
from typing import Any

import yaml
from yaml.error import Mark
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

_MERGE_TAG = "tag:yaml.org,2002:merge"


class DuplicateKeyError(yaml.YAMLError):
    """A mapping holds the same key twice.

    Attributes
    ----------
    key_path
        Dotted path of the key (``watchdog``, ``plant.damper.b1``, ``axes[0].key``).
    first_line, second_line
        1-based lines of the two occurrences.
    problem
        The message without the key: ``duplicate key (lines 12 and 40)``, with the
        columns when both are on one line (a flow mapping).
    """

    def __init__(self, key_path: str, first: Mark, second: Mark) -> None:
        self.key_path = key_path
        self.first_line = first.line + 1
        self.second_line = second.line + 1
        if self.first_line == self.second_line:
            where = f"line {self.first_line}, columns {first.column + 1} and {second.column + 1}"
        else:
            where = f"lines {self.first_line} and {self.second_line}"
        self.problem = f"duplicate key ({where})"
        super().__init__(f"{key_path}: {self.problem}")


class MergeKeyError(yaml.YAMLError):
    """A mapping uses a merge key (``<<``), which user files may not.

    Attributes
    ----------
    key_path
        Dotted path of the mapping's ``<<`` entry.
    line
        1-based line of the ``<<``.
    problem
        The message without the key.
    """

    def __init__(self, key_path: str, line: int) -> None:
        self.key_path = key_path
        self.line = line
        self.problem = (
            f"merge key '<<' (line {line}) is not accepted; write the keys out "
            "(a key beside a merge would silently override the merged one)"
        )
        super().__init__(f"{key_path}: {self.problem}")


def _key_text(node: Node) -> str:
    return str(node.value) if isinstance(node, ScalarNode) else f"<{type(node).__name__}>"


def _join(prefix: str, part: str) -> str:
    return f"{prefix}.{part}" if prefix else part


def _mapping_paths(root: Node) -> dict[int, str]:
    """Dotted path of every mapping node under ``root``, keyed by ``id(node)``.

    Each node is visited once, so aliases (shared nodes, or an "exponential" chain of
    them) cost nothing; a shared mapping is named by the first path that reaches it.
    """
    paths: dict[int, str] = {}
    seen: set[int] = set()
    stack: list[tuple[Node, str]] = [(root, "")]
    while stack:
        node, path = stack.pop()
        if id(node) in seen:
            continue
        seen.add(id(node))
        if isinstance(node, MappingNode):
            paths[id(node)] = path
            for key, value in reversed(node.value):
                stack.append((value, _join(path, _key_text(key))))
        elif isinstance(node, SequenceNode):
            for index, item in reversed(list(enumerate(node.value))):
                stack.append((item, f"{path}[{index}]"))
    return paths


class StrictLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses duplicate keys and merge keys at any depth.

    Raises :class:`DuplicateKeyError` or :class:`MergeKeyError` (both ``yaml.YAMLError``)
    from ``yaml.load(text, Loader=StrictLoader)``.
    """

    def __init__(self, stream: Any) -> None:
        super().__init__(stream)
        self._paths: dict[int, str] = {}

    def construct_document(self, node: Node) -> Any:
        self._paths = _mapping_paths(node)
        return super().construct_document(node)

    def construct_mapping(self, node: MappingNode, deep: bool = False) -> dict[Any, Any]:
        # Checked on the node as written, before the base class flattens merges and lets
        # a later key overwrite an earlier one.
        where = self._paths.get(id(node), "")
        first_seen: dict[Any, Node] = {}
        for key_node, _ in node.value:
            if key_node.tag == _MERGE_TAG:
                raise MergeKeyError(_join(where, "<<"), key_node.start_mark.line + 1)
            key = self.construct_object(key_node, deep=True)
            try:
                earlier = first_seen.get(key)
            except TypeError:
                continue  # unhashable key: the base class refuses it with its own message
            if earlier is not None:
                raise DuplicateKeyError(
                    _join(where, _key_text(key_node)), earlier.start_mark, key_node.start_mark
                )
            first_seen[key] = key_node
        return super().construct_mapping(node, deep=deep)


class _NamedText(io.StringIO):
    """Text with a ``name``, which PyYAML puts in its error marks instead of
    ``<unicode string>``."""

    def __init__(self, text: str, name: str) -> None:
        super().__init__(text)
        self.name = name


def parse_yaml(text: str, source: str | None = None) -> Any:
    """Parse one YAML document with :class:`StrictLoader`.

    Parameters
    ----------
    text
        The document.
    source
        Where it came from (a file name), shown in PyYAML's error messages.

    Returns
    -------
    Any
        What ``yaml.safe_load`` would return, when the document has no duplicate key and
        no merge key.

    Raises
    ------
    yaml.YAMLError
        Invalid YAML, or :class:`DuplicateKeyError` / :class:`MergeKeyError`.
    """
    stream: str | io.StringIO = text if source is None else _NamedText(text, source)
    return yaml.load(stream, Loader=StrictLoader)  # a SafeLoader subclass: no object tags
