"""Errors that the command line turns into one clear line and exit status 2."""


class InputError(ValueError):
    """A user-supplied file or argument is unusable; the message names file, place and expectation."""
