"""Views of a recording: the Rerun timeline (``viewer``) and matplotlib figures
(``plotting``)."""
