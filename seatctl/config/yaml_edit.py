"""Set dotted keys in a YAML file a person wrote, keeping its comments, key order and layout.

``calibrate-delay --write-config`` and ``tune`` both hand the user back their own config
with a few values changed. ruamel.yaml's round-trip mode does the editing: it keeps
comments (in their column), key order, quoting, anchors and flow style. What it cannot
keep, it would silently rewrite, so a file is edited only when ruamel reproduces it byte
for byte before the edit (trying the common indentation styles); otherwise the edit is
refused, naming the file. After the edit the text is read back with the strict parser and
must hold exactly the old values with the new ones set, and it replaces the target only
through a temporary file renamed over it, so a failed write leaves the old file whole.
"""

from __future__ import annotations

import io
import os
import tempfile
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

import yaml
from ruamel.yaml import YAML
from ruamel.yaml.comments import CommentedMap
from ruamel.yaml.error import YAMLError as RuamelYAMLError
from ruamel.yaml.representer import RoundTripRepresenter
from ruamel.yaml.tokens import CommentToken

from seatctl.config.strict_yaml import parse_yaml
from seatctl.errors import UsageError
from seatctl.io.textfile import MAX_YAML_BYTES, read_user_text

# Block indentation styles tried, as ruamel's (mapping, sequence, offset): two- and
# four-space mappings, sequences flush with their key or indented under it.
_INDENTS = ((2, 2, 0), (2, 4, 2), (4, 4, 0), (4, 6, 4), (4, 4, 2), (3, 3, 0), (3, 5, 2))


class _NullWordRepresenter(RoundTripRepresenter):
    """Writes ``null`` where a file spells it out (ruamel's default writes nothing)."""


def _represent_null(representer: Any, _data: None) -> Any:
    return representer.represent_scalar("tag:yaml.org,2002:null", "null")


# On the subclass: add_representer changes the class it is called on, for every user.
_NullWordRepresenter.add_representer(type(None), _represent_null)


def _dialects() -> Iterator[YAML]:
    for mapping, sequence, offset in _INDENTS:
        for null_word in (False, True):
            y = YAML(typ="rt")
            y.preserve_quotes = True
            y.width = 4096  # never re-wrap a long line the user wrote
            y.indent(mapping=mapping, sequence=sequence, offset=offset)
            if null_word:
                y.Representer = _NullWordRepresenter
            yield y


def _dump(y: YAML, data: Any) -> str:
    out = io.StringIO()
    y.dump(data, out)
    return out.getvalue()


def _round_trip(text: str, where: str) -> tuple[YAML, Any]:
    """A ruamel dialect that reproduces ``text`` exactly, and the document it loaded."""
    for y in _dialects():
        try:
            data = y.load(text)
        except RuamelYAMLError as exc:
            raise UsageError(f"{where} is not valid YAML: {exc}") from exc
        if data is None or _dump(y, data) == text:
            return y, data
    raise UsageError(
        f"{where}: cannot edit this file without rewriting parts of it the edit does not "
        "touch (mixed indentation or an unusual layout); file not written, set the keys "
        "by hand"
    )


def _move_trailing_comment(node: CommentedMap, new_key: str) -> None:
    # ruamel attaches the blank lines and comments that follow a mapping's last key to that
    # key, so a key appended after it would land below a comment introducing the next
    # section. Hand everything after the last key's own line to the new key.
    last: Any = node
    key: Any = None
    while isinstance(last, CommentedMap) and len(last):
        key = list(last.keys())[-1]
        if key == new_key and last is node:
            key = list(last.keys())[-2] if len(last) > 1 else None
            if key is None:
                return
        if isinstance(last[key], CommentedMap) and len(last[key]):
            last = last[key]
            continue
        break
    if key is None or not isinstance(last, CommentedMap):
        return
    entry = last.ca.items.get(key)
    token = entry[2] if entry and len(entry) > 2 else None
    if not isinstance(token, CommentToken) or "\n" not in token.value:
        return
    own, _, rest = token.value.partition("\n")
    if not rest:
        return
    token.value = own + "\n"
    entry = node.ca.items.setdefault(new_key, [None, None, None, None])
    mine = entry[2]
    if isinstance(mine, CommentToken):
        mine.value = mine.value.rstrip("\n") + "\n" + rest
    else:
        entry[2] = CommentToken("\n" + rest, token.start_mark)


def _set(data: CommentedMap, path: list[str], value: Any, added_comment: str, where: str) -> None:
    node = data
    for depth, part in enumerate(path[:-1]):
        child = node.get(part)
        if child is None:
            child = CommentedMap()
            node[part] = child
            _move_trailing_comment(node, part)
        elif not isinstance(child, CommentedMap):
            dotted = ".".join(path[: depth + 1])
            raise UsageError(f"{where}: {dotted} is not a mapping; cannot set {'.'.join(path)}")
        node = child
    key = path[-1]
    if key in node:
        node[key] = value
        return
    node[key] = value
    if added_comment and not node.fa.flow_style():
        node.yaml_add_eol_comment(f"# {added_comment}", key)
    _move_trailing_comment(node, key)


def _expected(before: dict[str, Any], values: Mapping[str, Any]) -> dict[str, Any]:
    expected: dict[str, Any] = {**before}
    for dotted, value in values.items():
        node = expected
        *parents, key = dotted.split(".")
        for part in parents:
            child = node.get(part)
            node[part] = {} if child is None else dict(child)
            node = node[part]
        node[key] = value
    return expected


def edit_yaml_text(
    text: str, values: Mapping[str, Any], *, where: str, added_comment: str = ""
) -> str:
    """The YAML ``text`` with each dotted key of ``values`` set, everything else kept.

    Existing keys keep their line, comment and column; a missing key is added as the last
    key of its mapping (with ``added_comment`` on its line), a missing section is added at
    the end. Windows line ends are kept.

    Parameters
    ----------
    text
        The YAML document (a mapping at the top level, or empty).
    values
        ``{"controller.tau_c_s": 0.043, ...}``; values are plain YAML scalars.
    where
        The file's name, for messages.
    added_comment
        Comment text (without ``#``) put after each key the edit adds.

    Returns
    -------
    str
        The edited text.

    Raises
    ------
    UsageError
        Naming ``where``: not valid YAML, not a mapping, a layout ruamel.yaml cannot
        reproduce, a dotted key through a value, or an edit that would change other keys.
    """
    try:
        # Strict first: with a key twice the edit could land where the reader ignores it.
        before = parse_yaml(text, where) if text.strip() else {}
    except yaml.YAMLError as exc:
        raise UsageError(f"{where} is not valid YAML: {exc}") from exc
    if before is None:
        before = {}
    if not isinstance(before, dict):
        raise UsageError(f"{where} must hold a mapping at the top level")
    crlf = "\r\n" in text
    plain = text.replace("\r\n", "\n") if crlf else text
    if plain and not plain.endswith("\n"):
        plain += "\n"  # ruamel ends the last line; the only change to the old text
    y, data = _round_trip(plain, where)
    if data is None:
        # Empty, or comments only: keep them as they are and add the keys below.
        fresh = CommentedMap()
        for dotted, value in values.items():
            _set(fresh, dotted.split("."), value, added_comment, where)
        edited = plain + _dump(y, fresh)
    else:
        for dotted, value in values.items():
            _set(data, dotted.split("."), value, added_comment, where)
        edited = _dump(y, data)
    try:
        after = parse_yaml(edited, where)
    except yaml.YAMLError as exc:  # pragma: no cover - a bug in the edit, not user input
        raise UsageError(f"{where}: the edit produced invalid YAML ({exc}); not written") from exc
    if after != _expected(before, values):
        raise UsageError(
            f"{where}: could not set {', '.join(values)} without changing other keys; "
            "file not written (set them by hand)"
        )
    return edited.replace("\n", "\r\n") if crlf else edited


def write_text_atomically(
    target: Path, text: str, check: Callable[[Path], object] | None = None
) -> Path:
    """Replace ``target`` by ``text`` through a temporary file renamed over it.

    Parameters
    ----------
    target
        The file to write; its permission bits are kept when it exists.
    text
        The new contents.
    check
        Called with the temporary file's path before it replaces anything (e.g. the config
        loader); whatever it raises leaves ``target`` untouched.

    Returns
    -------
    Path
        ``target``.

    Raises
    ------
    UsageError
        Naming ``target`` when it cannot be written.
    """
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent)
    except OSError as exc:
        raise UsageError(f"{target}: cannot write ({exc.strerror})") from None
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        if check is not None:
            check(tmp)
        if target.exists():
            os.chmod(tmp, target.stat().st_mode & 0o7777)
        os.replace(tmp, target)
    except OSError as exc:
        raise UsageError(f"{target}: cannot write ({exc.strerror})") from None
    finally:
        tmp.unlink(missing_ok=True)
    return target


def edit_yaml_file(
    source: Path,
    values: Mapping[str, Any],
    *,
    target: Path | None = None,
    header: str = "",
    added_comment: str = "",
    check: Callable[[Path], object] | None = None,
) -> Path:
    """Set dotted keys of the YAML file ``source`` and write it to ``target`` atomically.

    Parameters
    ----------
    source
        The YAML file to edit.
    values
        ``{"dotted.key": value}`` to set.
    target
        Where to write; ``None`` edits ``source`` in place.
    header
        Comment lines (each ending in a newline) put before the document.
    added_comment
        Comment put after each key the edit adds.
    check
        Called with the written temporary file before it replaces ``target``.

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    UsageError
        Naming the file, for every reason :func:`edit_yaml_text` and
        :func:`write_text_atomically` give, and when ``source`` cannot be read.
    """
    from seatctl.errors import InputFileError

    try:
        text = read_user_text(source, max_bytes=MAX_YAML_BYTES, what="a YAML config file")
    except InputFileError as exc:
        raise UsageError(f"{source}: {exc.problem}") from exc
    edited = edit_yaml_text(text, values, where=str(source), added_comment=added_comment)
    return write_text_atomically(source if target is None else target, header + edited, check)
