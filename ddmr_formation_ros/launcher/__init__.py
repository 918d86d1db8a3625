"""The Python launcher: starts the graph as processes, supervises them, stops them cleanly."""
