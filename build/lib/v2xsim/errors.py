"""The one exception type for user mistakes; the CLI prints it as one line, never a traceback."""


class UserError(Exception):
    """Bad input from the user (a value, a path, a config): the message names it and what is allowed."""
