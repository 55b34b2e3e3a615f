"""Error types shared by every module.

`InputError` is the one exception that means "the user gave us something we cannot use";
the command line turns it into a one-line message on standard error and exit status 2.
Anything else escaping to the command line is an internal failure (exit status 1).
"""


import sys


def notice(message: str):
    """One line on standard error about something the run did on its own (dropped triangles, a
    recomputed cache entry), so that nothing is changed silently."""
    print(f"lumiscape: {' '.join(str(message).split())}", file=sys.stderr)


class InputError(ValueError):
    """Bad input: a file, key or value that is wrong, missing or out of range.

    The message is a single line that names the problem (file, key, value, allowed range).
    """

    def __init__(self, message: str):
        super().__init__(" ".join(str(message).split()))


class GLUnavailableError(InputError):
    """The requested OpenGL backend cannot start (library missing or GL too old)."""


def require_range(name: str, value, low=None, high=None, *, integer=False, odd=False):
    """Validate a scalar parameter and return it converted (int or float).

    Raises InputError naming `name`, the value and the allowed range.
    """
    if isinstance(value, (bool, str)) or value is None:  # TOML's "5" is text, not a number
        raise InputError(f"{name} = {value!r}: expected {'an integer' if integer else 'a number'}")
    try:
        number = int(value) if integer else float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} = {value!r}: expected {'an integer' if integer else 'a number'}") from None
    except OverflowError:  # int(inf)
        raise InputError(f"{name} = {value!r}: expected a finite integer") from None
    if integer and number != value:
        raise InputError(f"{name} = {value!r}: expected an integer")
    if not integer and not (number == number and abs(number) != float("inf")):
        raise InputError(f"{name} = {value!r}: expected a finite number")
    if (low is not None and number < low) or (high is not None and number > high):
        lo = "-inf" if low is None else low
        hi = "inf" if high is None else high
        raise InputError(f"{name} = {value!r}: out of range [{lo}, {hi}]")
    if odd and number % 2 != 1:
        raise InputError(f"{name} = {value!r}: must be odd")
    return number
