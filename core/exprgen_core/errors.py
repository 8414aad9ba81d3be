"""Errors the command line prints as a one-line message instead of a traceback."""


class UserError(Exception):
    """A problem with what the user asked for (a missing file, an unknown name); the message names the fix."""
