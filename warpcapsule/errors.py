"""Errors a user meets before any work: a scene (or an option) that cannot run."""


class SceneError(ValueError):
    """A scene or option that cannot run; the message names the field and the allowed values."""
