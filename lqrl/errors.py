"""The one error type for bad input from a person or a caller."""


class InputError(ValueError):
    """A value supplied from outside is wrong; the message says what is wrong and how to fix it.

    The command line turns it into a one-line message and exit code 2.
    """


class Fault(RuntimeError):
    """Something outside the person's input failed (e.g. a Dask scheduler that cannot be reached
    or lost its workers); the message says what, in one line.

    The command line turns it into that line and exit code 1.
    """
