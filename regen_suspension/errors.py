"""Exceptions shared across the package.

Every error a user can cause derives from :class:`UserError`; the CLI prints its
message as one line and exits non-zero instead of showing a traceback.
"""

from __future__ import annotations

__all__ = ["ConfigError", "UserError"]


class UserError(Exception):
    """A problem with the user's input (argument, file, parameter), with a readable message."""


class ConfigError(UserError):
    """A configuration value is missing or invalid.

    Deliberately not a :class:`ValueError`: argparse turns a ``ValueError`` raised
    inside a ``type=`` function into "invalid <type> value", which would hide the
    file and key this error names. The CLI prints it as one line (traceback with
    ``--debug``), also when it is raised while the arguments are parsed.

    Parameters
    ----------
    message
        What is wrong and what is expected.
    key
        Dotted key of the offending value, e.g. ``"quarter_car.front.m_s"``.
    source
        File (or other source) the value came from.
    """

    def __init__(self, message: str, key: str | None = None, source: str | None = None) -> None:
        self.key = key
        self.source = source
        where = ""
        if source and key:
            where = f"{source}: {key}: "
        elif source:
            where = f"{source}: "
        elif key:
            where = f"{key}: "
        super().__init__(f"{where}{message}")
