"""Errors a user can cause with their input files."""


class InputError(ValueError):
    """Input that cannot be used; the message names the file, feature, ring and vertex."""
