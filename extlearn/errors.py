"""The one exception type the command line turns into a one-line message."""


class ExtlearnError(Exception):
    """A problem with the user's input (a file, an argument) that has a clear one-line cause.

    The CLI prints ``error: <message>`` and exits with status 2 instead of a traceback, so the
    message must name the file or argument and what was expected.
    """
