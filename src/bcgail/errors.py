"""Errors the command line turns into one ``error: ...`` line."""


class UserError(ValueError):
    """Bad input from the user: a wrong flag, file or value.

    The message must say what is wrong and how to fix it; the command line prints it as
    ``error: <message>`` and exits with status 2, without a traceback. The Python API
    raises it as it is: a ``ValueError``, with the same message.
    """


class NumericalError(Exception):
    """A loss, reward or parameter became NaN or infinite.

    The command line prints it as one ``error:`` line and exits with status 3; the last
    good checkpoint is kept.
    """


def install_hint(extra: str) -> str:
    """How to install an optional extra, worded the same in every message: the released
    package first, then the form for a checkout."""
    return f"pip install 'bcgail[{extra}]' (in a checkout: pip install -e '.[{extra}]')"
