"""The one exception type for a user's mistake (RELIABILITY.md).

``UsageError`` is raised where a value the user supplied — a command-line argument, a config
file, a catalogue or checkpoint file, an API argument — is missing, malformed or out of range.
It is a ``ValueError``, so library callers can keep catching ``ValueError``; the ``startrack``
command prints it as one line ``startrack: error: ...`` and exits with status 2, while any other
exception (a bug) keeps its traceback.
"""

from __future__ import annotations


class UsageError(ValueError):
    """A mistake in what the user gave (argument, config, input file), not a bug."""
