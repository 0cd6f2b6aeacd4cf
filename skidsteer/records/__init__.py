"""Records: the MCAP recording (``recording``), a run to and from its file (``run_file``), a
machine's measured logs (``logs``), and files written whole or not at all (``atomic``)."""
