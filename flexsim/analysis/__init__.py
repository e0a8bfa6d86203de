"""What a run shows: its vibration and load metrics (``metrics``) and its rerun recording
(``rerun_log``).
"""
