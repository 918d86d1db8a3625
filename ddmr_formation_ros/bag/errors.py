"""The one error type of the bag tools."""

from __future__ import annotations


class BagError(Exception):
    """A bag cannot be written or read; the message is one line meant for the user.

    Raised instead of the underlying library's error (rosbags, mcap, OSError) so that the
    command line can print it as is and exit non-zero.
    """


def first_line(err: BaseException) -> str:
    """An exception's first line of text (its type's name if it has none)."""
    return (str(err).splitlines() or [type(err).__name__])[0]
