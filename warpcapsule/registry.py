"""Named registries of interchangeable components (meshes, membrane forces, far and near fields, velocity
solves, integrators' tableaux), in the manner of Dedalus' timestepper registry: a scene names an entry,
tests loop over them, and a new variant is one registered class."""

from __future__ import annotations

from .errors import SceneError


class Registry:
    """name -> class, for the scene key `field` (used in the error of an unknown name)."""

    def __init__(self, kind: str, field: str):
        self.kind = kind
        self.field = field
        self.entries: dict = {}

    def register(self, cls):
        if cls.name in self.entries:
            raise ValueError(f"{self.kind} {cls.name!r} registered twice")
        self.entries[cls.name] = cls
        return cls

    def get(self, name: str):
        try:
            return self.entries[name]
        except KeyError:
            raise SceneError(f"{self.field} = {name!r}: allowed values are "
                             f"{', '.join(map(repr, self.entries))}") from None

    def __getitem__(self, name: str):
        return self.get(name)

    def __iter__(self):
        return iter(self.entries)

    def __contains__(self, name) -> bool:
        return name in self.entries

    def __len__(self) -> int:
        return len(self.entries)

    def names(self) -> tuple:
        return tuple(self.entries)
