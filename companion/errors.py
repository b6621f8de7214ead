"""The package's exception hierarchy (STYLE.md §8).

Library code raises these; only the command-line entry points map them to exit codes
(2 for bad input, 1 for runtime failures).
"""

from __future__ import annotations


class SelosError(Exception):
    """Base class of every error this project raises on purpose."""


class ConfigError(SelosError, ValueError):
    """A configuration or scenario value is missing, unknown, mistyped or out of range."""


class MissionError(SelosError, ValueError):
    """A mission (file or downloaded) cannot be read or cannot be followed."""


class LinkError(SelosError, ConnectionError):
    """A MAVLink peer cannot be reached, or stopped answering."""


class LogError(SelosError, ValueError):
    """A log cannot be written as asked, or a file is not a readable selos MCAP log."""


class HeaderlessLogError(LogError):
    """A log file that ends before its header: empty, or cut inside its magic or header.
    A writer killed between creating a file and flushing its header leaves it so (the last
    file of a rotated log after a SIGKILL): nothing was logged in it, and `report` skips it
    with a note."""
