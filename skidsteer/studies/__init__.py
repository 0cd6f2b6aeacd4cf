"""Studies over many runs: scores and sweeps (``evaluation``), the alarms' ROC (``roc``), the
design map (``design_map``), the paper's results beside this project's (``paper``), and the
identification's validation on hidden plants (``id_validation``)."""
