"""The one exception type the command line turns into a one-line message."""


class ExtlearnError(Exception):
    """A problem with the user's input (a file, an argument) that has a clear one-line cause.

    The CLI prints ``error: <message>`` and exits with status 2 instead of a traceback, so the
    message must name the file or argument and what was expected. A message about one setting
    passes ``setting="out"``: it reads ``out …`` to a user of the Python API or of a spec, and
    the command line shows it as ``--out …``.
    """

    def __init__(self, message: str, setting: str | None = None):
        self.setting = setting
        super().__init__(f"{setting} {message}" if setting else message)

    def for_command_line(self) -> str:
        text = str(self)
        if self.setting:
            return "--" + self.setting.replace("_", "-") + text[len(self.setting):]
        return text


def first_line(error: BaseException, limit: int = 200) -> str:
    """An exception's message cut to one line (what a one-line error can quote of it); its type
    name where it has no message."""
    text = str(error).strip()
    return text.splitlines()[0][:limit] if text else type(error).__name__
