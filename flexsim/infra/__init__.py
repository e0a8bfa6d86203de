"""Infrastructure every other part builds on: the exception classes and their exit codes
(``errors``), atomic writes and the write journal (``atomic``), the user cache folders
(``cache``), bounded input files (``files``), progress lines (``progress``), run provenance
(``provenance``), option checks (``option_rules``) and the packages' lazy exports
(``exports``).
"""
