"""Errors a user can fix: the command line prints them as one line and exits with status 2."""

from __future__ import annotations


class UserError(Exception):
    """An error caused by the user's input (arguments, files, data); printed as one line."""
