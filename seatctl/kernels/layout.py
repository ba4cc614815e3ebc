"""State and coefficient vector layouts of the kernels, each declared once.

A kernel keeps its state in one flat float array (numba passes an array almost for free,
where every field of a tuple costs a conversion). Which slots belong to what is declared
once as a :class:`Layout` of named blocks; the module constants the kernels index with
are read off the declaration, so no offset is ever numbered by hand::

    _STATE = declare_layout("estimator", ("offset_seat", 1), ("g_seat", 2), ...)
    _G_SEAT = _STATE["g_seat"]
    STATE_SIZE = _STATE.size

numba freezes module-level integers into the machine code, so indexing through these
constants costs exactly what indexing through a literal costs. Every declared layout is
kept in :data:`LAYOUTS` for the test that checks them all.
"""

from __future__ import annotations

from collections.abc import Iterator

#: Every layout declared so far, in declaration order (for the checks in the tests).
LAYOUTS: list[Layout] = []


class Layout:
    """Named blocks laid end to end from slot 0, in the order they were declared.

    Parameters
    ----------
    name
        What the vector is (``"estimator state"``), for messages.
    blocks
        ``(block name, length)`` pairs; lengths are whole numbers of at least 1.
    """

    __slots__ = ("_lengths", "_offsets", "name", "size")

    def __init__(self, name: str, blocks: tuple[tuple[str, int], ...]) -> None:
        self.name = name
        self._offsets: dict[str, int] = {}
        self._lengths: dict[str, int] = {}
        at = 0
        for block, length in blocks:
            if block in self._offsets:
                raise ValueError(f"{name}: block {block!r} declared twice")
            if not isinstance(length, int) or length < 1:
                raise ValueError(f"{name}: block {block!r} has length {length!r}, needs >= 1")
            self._offsets[block] = at
            self._lengths[block] = length
            at += length
        #: Slots in the whole vector.
        self.size = at

    def __getitem__(self, block: str) -> int:
        """Offset of ``block``'s first slot."""
        try:
            return self._offsets[block]
        except KeyError:
            raise KeyError(f"{self.name} has no block {block!r}") from None

    def length(self, block: str) -> int:
        """Number of slots of ``block``."""
        return self._lengths[block]

    def names(self) -> tuple[str, ...]:
        """Block names in slot order."""
        return tuple(self._offsets)

    def spans(self) -> Iterator[tuple[str, int, int]]:
        """``(block, first slot, slot after the last)`` in slot order."""
        for block, at in self._offsets.items():
            yield block, at, at + self._lengths[block]

    def __repr__(self) -> str:
        return f"Layout({self.name!r}, size={self.size})"


def declare_layout(name: str, *blocks: tuple[str, int]) -> Layout:
    """Declare a vector's layout once and register it in :data:`LAYOUTS`.

    Parameters
    ----------
    name
        What the vector is, for messages.
    *blocks
        ``(block name, length)`` pairs in slot order.

    Returns
    -------
    Layout
        The offsets (``layout["block"]``) and the total ``size``.
    """
    layout = Layout(name, blocks)
    LAYOUTS.append(layout)
    return layout
