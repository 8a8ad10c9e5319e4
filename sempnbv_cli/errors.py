"""User-facing errors: the CLI prints their message on one line and exits with code 2 (as it does for OS errors:
a missing permission, a file where a folder should be, a full disk; see `cli.common.user_errors`)."""


class SempnbvError(Exception):
    """Base class for errors caused by the user's input (files, configs, arguments)."""


class ConfigError(SempnbvError):
    """A configuration value is missing, malformed or out of range."""


class InputError(SempnbvError, ValueError):
    """An input file (mesh, scene, dataset) is unreadable or violates its format."""
