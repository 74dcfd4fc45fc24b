"""The error of input that cannot be run: a scene's key, an override, a device or a report's
argument (docs/design.md). Below every other module, so that any may raise it; the CLI turns it
into exit status 2. ``jellywarp.scene`` re-exports it."""


class SceneError(ValueError):
    """A scene that cannot be run; the message says which key and what is allowed."""
