"""User-facing errors: the CLI prints their message on one line and exits with code 2."""


class SempnbvError(Exception):
    """Base class for errors caused by the user's input (files, configs, arguments)."""


class ConfigError(SempnbvError):
    """A configuration value is missing, malformed or out of range."""


class InputError(SempnbvError, ValueError):
    """An input file (mesh, scene, dataset) is unreadable or violates its format."""
