"""One registry per extension point.

Riemann solvers, limiters, time integrators, RBF kernels, ROM families and
sweep backends are each registered by name in a :class:`Registry` and looked up
with :meth:`Registry.get`; tests parametrise over ``registry.names()`` so that
a new scheme is tested the day it is added (cf. Dedalus ``@add_scheme``)::

    riemann_solvers = Registry("Riemann solver")

    @riemann_solvers.register("roe")
    def roe(ul, ur, n, out): ...

    flux = riemann_solvers.get("roe")
"""

from __future__ import annotations

from typing import Any, Callable, Iterator


class Registry:
    """A name -> object map with clear errors for unknown names."""

    def __init__(self, kind: str):
        self.kind = kind
        self._items: dict[str, Any] = {}

    def register(self, name: str | None = None) -> Callable[[Any], Any]:
        """Decorator registering a function or class under ``name``.

        Without ``name`` the object's ``name`` attribute (classes) or
        ``__name__`` is used.
        """

        def deco(obj):
            key = name or getattr(obj, "name", None) or obj.__name__
            if key in self._items and self._items[key] is not obj:
                raise ValueError(f"{self.kind} {key!r} is already registered")
            self._items[key] = obj
            return obj

        return deco

    def add(self, name: str, obj: Any) -> Any:
        """Register ``obj`` under ``name`` (non-decorator form)."""
        return self.register(name)(obj)

    def get(self, name: str) -> Any:
        try:
            return self._items[name]
        except KeyError:
            raise KeyError(f"unknown {self.kind} {name!r}; available: {sorted(self._items)}") from None

    def names(self) -> list[str]:
        return sorted(self._items)

    def __contains__(self, name: str) -> bool:
        return name in self._items

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        return len(self._items)

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}, {self.names()})"
