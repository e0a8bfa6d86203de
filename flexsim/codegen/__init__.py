"""Compiled CasADi code: C generation, compilation and the cache of shared libraries keyed by
their source (``library``), the background compile job (``compile_job``).
"""
