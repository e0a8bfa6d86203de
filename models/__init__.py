"""The robot's parameter files (``elrob.toml``, the single source of truth; ``reduced.toml``;
the mismatch studies' ``mismatch*.toml``) and the generated MJCF robot ``elrob.xml``: package data
of ``flexsim.models`` (:func:`flexsim.model.params.models_dir`)."""
