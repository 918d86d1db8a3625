"""The one error type of the bag tools."""

from __future__ import annotations


class BagError(Exception):
    """A bag cannot be written or read; the message is one line meant for the user.

    Raised instead of the underlying library's error (rosbags, mcap, OSError) so that the
    command line can print it as is and exit non-zero.
    """
