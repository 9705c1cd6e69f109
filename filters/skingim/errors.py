"""Project error types.

`SkingimError` is raised for user errors (bad input files, bad parameters). The CLI turns it into one
line on stderr and exit code 2; library callers can catch it like a `ValueError`.
"""


class SkingimError(ValueError):
    """A user error: names the file (and frame) and what is wrong."""


class FormatError(SkingimError):
    """A file that is truncated, corrupted, of a wrong version or missing a member."""


class BoundUnreachable(SkingimError):
    """An error bound the encoder cannot reach with the settings given (connectivity gim at a bound
    its geometry image cannot resample within): a result to report, not a fault."""
