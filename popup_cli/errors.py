"""The one exception family popup raises for expected failures.

The CLI turns these into one line on stderr and the exit code they carry
(DESIGN.md §5): 2 for bad usage or bad input, 1 for processing that failed.
"""


class PopupError(Exception):
    """Base class of popup's expected errors; ``exit_code`` is the CLI's status."""

    exit_code = 1


class InputError(PopupError, ValueError):
    """The input (a file, a bundle, an array, an option) is not what was expected."""

    exit_code = 2


class ProcessingError(PopupError, RuntimeError):
    """Valid input on which the processing could not produce a result."""

    exit_code = 1


class MissingDependencyError(PopupError, ImportError):
    """An optional dependency a command needs is not installed."""

    exit_code = 2
