"""The base of every component: a name in its registry, the device arrays it owns, and the outputs
other components and analyses read by name (never another object's private buffers)."""

from __future__ import annotations


class Component:
    """kind: the registry it lives in; name: its entry there; passes: the kernel launches of one
    evaluation, in order (what a scene runs: tests check a plain scene runs only what it must);
    outputs: name -> device array, documented in each class's docstring."""

    kind = "component"
    name = ""
    passes: tuple = ()

    def __init__(self, model):
        self.model = model
        self.outputs: dict = {}

    @classmethod
    def needs(cls, scene) -> bool:
        """Whether a scene needs this component (a scene runs only what it needs)."""
        return True

    def output(self, key: str):
        try:
            return self.outputs[key]
        except KeyError:
            raise KeyError(f"{self.kind} {self.name!r} has no output {key!r}; it has "
                           f"{', '.join(sorted(self.outputs))}") from None

    def _zeros(self, key: str, dtype, shape):
        """Allocate an output array once (device arrays are made at construction, never per step)."""
        a = self.model.zeros(dtype, shape)
        self.outputs[key] = a
        return a
