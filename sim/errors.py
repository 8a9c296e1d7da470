"""The simulator's configuration error, shared by the modules that read the task YAML."""


class SceneConfigError(ValueError):
    """The task configuration (or a name asked of it) is invalid; the message names the key and the fix."""
