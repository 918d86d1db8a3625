"""The ``ddmr-formation`` command line."""
