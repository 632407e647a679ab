"""The one exception type for mistakes a user can fix.

Anything raised as :class:`TroupeError` reaches the user as a single line
``troupe: error: <message>`` with exit status 2 (see :mod:`troupe.cli.main`). Every
other exception is a bug in troupe and keeps its traceback.
"""


class TroupeError(Exception):
    """A user-facing error: bad input, a missing file, an impossible request."""

    def __init__(self, message: object = ""):
        # One line, whatever the message quotes (a library's multi-line error, a file's text).
        super().__init__(" ".join(str(message).split()))
