"""
Kinds chosen by name (the mock's plants, the identification models): one spelling, one lookup.

A kind's name is spelled with hyphens (``rigid-body``), as users type it (``--model
rigid-body``, ``model:=rigid-body``). :func:`kind_name` maps the other spelling (``rigid_body``,
as the mock's ``dynamics.model`` has it) and the case to it, once, for every registry. A
registry holds small objects with a ``name``; adding a kind is one more entry. No ROS import.

>>> kind_name(' Rigid_Body ')
'rigid-body'
"""

from __future__ import annotations

from typing import Generic, Iterable, Iterator, Protocol, TypeVar


class Named(Protocol):
    """A kind: anything with its name, spelled as :func:`kind_name` gives it."""

    name: str


T = TypeVar('T', bound=Named)


def kind_name(text: str) -> str:
    """Return the one spelling of a kind's name: lower case, hyphens for underscores."""
    return str(text).strip().lower().replace('_', '-')


class Registry(Generic[T]):
    """
    The kinds of one concept, by name, in their order (the first is no default of its own).

    ``what`` names the choice in errors (a parameter, an option); ``error`` is the exception
    :meth:`get` raises for an unknown name (a ValueError subclass).
    """

    def __init__(self, what: str, kinds: Iterable[T], error: type = ValueError) -> None:
        self.what, self.error = what, error
        self._kinds: dict[str, T] = {}
        for kind in kinds:
            if kind_name(kind.name) != kind.name:
                raise ValueError(f'{what}: spell {kind.name!r} as {kind_name(kind.name)!r}')
            if kind.name in self._kinds:
                raise ValueError(f'{what}: {kind.name!r} is registered twice')
            self._kinds[kind.name] = kind

    @property
    def names(self) -> tuple[str, ...]:
        """Return the kinds' names, in order."""
        return tuple(self._kinds)

    def __iter__(self) -> Iterator[T]:
        return iter(self._kinds.values())

    def __contains__(self, text: object) -> bool:
        return isinstance(text, str) and kind_name(text) in self._kinds

    def get(self, text: str) -> T:
        """Return the kind ``text`` names, in either spelling; ``error`` naming the choices."""
        if text not in self:
            raise self.error(f'{self.what} must be one of {", ".join(self.names)}, got {text!r}')
        return self._kinds[kind_name(text)]
