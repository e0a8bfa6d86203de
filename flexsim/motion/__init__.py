"""Motions: the path of eq. (24) (``path``), a plan's integrator chain (``chain``), the
trajectory and its file (``trajectory``), input shapers (``shaping``) and random motions of the
workspace (``workspace``).
"""
