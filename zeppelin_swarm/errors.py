"""Exception hierarchy. Every error a user can cause derives from ZeppelinError.

The command line turns a ZeppelinError into one line on stderr and exit status 2.
"""

__all__ = ['ZeppelinError', 'ScenarioError', 'AssumptionError', 'ParameterError']


class ZeppelinError(Exception):
    """Base class: a problem the user can act on (bad file, bad parameter, violated assumption)."""


class ScenarioError(ZeppelinError):
    """A scenario or configuration file is malformed.

    Parameters
    ----------
    source : str
        File path (or other origin) of the document.
    key : str
        Dotted path of the offending key, e.g. ``followers[1].A``.
    expected : str
        What was expected there, in words.
    """

    def __init__(self, source, key, expected):
        self.source, self.key, self.expected = str(source), str(key), str(expected)
        where = f'{self.source}: {self.key}' if self.key else self.source
        super().__init__(f'{where}: {self.expected}')


class AssumptionError(ZeppelinError):
    """A scenario violates one of the paper's Assumptions 1-4 (the message names which)."""


class ParameterError(ZeppelinError):
    """A node parameter (``-p``, ``--params-file``) is unknown, of the wrong type or out of range."""
