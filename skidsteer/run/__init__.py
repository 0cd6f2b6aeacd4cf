"""A run: what the operator does (``scenarios``, ``operator``), what the machine measures
(``sensors``), the controllers (``control``) and their compiled 5 ms sample
(``control_sample``), the interface for a controller of one's own (``controller``) and the
practitioners' feedback controllers on it (``practitioners``), the parameter set
(``params``), the one run loop (``simulation``) and many runs at once (``batch``), and what a
run yields: its energy (``energy``) and its observer's score against the truth
(``scoring``)."""
