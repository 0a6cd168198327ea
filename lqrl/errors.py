"""The one error type for bad input from a person or a caller."""


class InputError(ValueError):
    """A value supplied from outside is wrong; the message says what is wrong and how to fix it.

    The command line turns it into a one-line message and exit code 2.
    """
