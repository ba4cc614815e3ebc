"""The one context-manager base: ``with thing:`` opens it and always closes it.

Backends, recorders, notifiers, executors and trial runners all hold something that must
be given back (a link, a writer process, a socket, worker processes) whatever way the
``with`` block ends. They subclass :class:`Resource` and write only :meth:`~Resource.open`
(when entering needs work) and :meth:`~Resource.close`. It lives in ``hal`` because the
drivers use it and may import nothing but ``hal``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from types import TracebackType
from typing import Self


class Resource(ABC):
    """Something opened on entering a ``with`` block and closed on leaving it.

    Leaving closes on every path (normal end, exception, KeyboardInterrupt) and never
    swallows the exception.
    """

    def open(self) -> None:  # noqa: B027 - entering is a no-op for most resources
        """Acquire what the resource holds; called by ``__enter__``. Default: nothing."""

    @abstractmethod
    def close(self) -> object:
        """Release what the resource holds; called by ``__exit__``."""

    def __enter__(self) -> Self:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
