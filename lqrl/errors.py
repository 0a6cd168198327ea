"""The error types: bad input from a person or a caller (InputError, exit 2), and a failure of
something a command relies on (Fault, exit 1) — of the controller process or the machine
(ControllerFault) or of the robot (RobotFault); ``one_line`` for echoing what a person wrote."""


def one_line(text: str, limit: int = 300) -> str:
    """``text`` as one printable line (control characters escaped) of at most ``limit``
    characters: what a person typed is echoed back, whatever it holds."""
    text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)
    return text if len(text) <= limit else text[:limit - 3] + "..."


class InputError(ValueError):
    """A value supplied from outside is wrong; the message says what is wrong and how to fix it.

    The command line turns it into a one-line message and exit code 2.
    """


class Fault(RuntimeError):
    """Something outside the person's input failed (e.g. a Dask scheduler that cannot be reached
    or lost its workers); the message says what, in one line.

    The command line turns it into that line and exit code 1.
    """


class ControllerFault(Fault):
    """The 1 kHz controller process failed: it did not start (in time), it crashed, or it has
    stopped; or serve is stopping and starts none. Not the person's mistake: exit code 1."""


class RobotFault(Fault):
    """The robot failed: its card or driver reports an error, an amplifier is at fault, a
    calibration found no hard stop. Not the person's mistake: exit code 1."""
