"""The CLI boundary: popup's errors become one line on stderr and an exit code."""

from __future__ import annotations

import sys
import warnings
from contextlib import contextmanager

import typer

from popup_cli.errors import PopupError


def say(stage, message):
    """One line of progress or information on stderr."""
    print(f"popup {stage}: {message}", file=sys.stderr, flush=True)


@contextmanager
def stage(name, debug=False):
    """Run a command body; map failures to DESIGN.md §5's lines and exit codes."""

    def show(message, category, filename, lineno, file=None, line=None):
        print(f"popup {name}: warning: {message}", file=sys.stderr, flush=True)

    old = warnings.showwarning
    warnings.showwarning = show
    try:
        yield
    except PopupError as exc:
        if debug:
            raise
        print(f"popup {name}: error: {exc}", file=sys.stderr, flush=True)
        raise typer.Exit(exc.exit_code) from None
    except KeyboardInterrupt:
        print(f"popup {name}: interrupted", file=sys.stderr, flush=True)
        raise typer.Exit(130) from None
    except BrokenPipeError:
        raise typer.Exit(1) from None
    except MemoryError:
        print(f"popup {name}: error: out of memory", file=sys.stderr, flush=True)
        raise typer.Exit(1) from None
    except (typer.Exit, typer.Abort, SystemExit):
        raise
    except Exception as exc:  # an unexpected failure: still one line, unless --debug
        if debug:
            raise
        print(f"popup {name}: error: internal error: {type(exc).__name__}: {exc} "
              f"(rerun with --debug for the traceback)", file=sys.stderr, flush=True)
        raise typer.Exit(1) from None
    finally:
        warnings.showwarning = old


def check_option(option, value, *, low=None, high=None, low_open=False, high_open=False,
                 odd=False):
    """Refuse an out-of-range or NaN option value in one line naming the option
    (exit 2). ``None`` (the option's default of "automatic") passes."""
    import math

    from popup_cli.errors import InputError

    if value is None:
        return value
    if isinstance(value, float) and not math.isfinite(value):
        raise InputError(f"{option} must be a finite number, got {value}")
    if low is not None and (value <= low if low_open else value < low):
        raise InputError(f"{option} must be {'>' if low_open else '≥'} {low}, got {value}")
    if high is not None and (value >= high if high_open else value > high):
        raise InputError(f"{option} must be {'<' if high_open else '≤'} {high}, got {value}")
    if odd and int(value) % 2 == 0:
        raise InputError(f"{option} must be odd, got {value}")
    return value
