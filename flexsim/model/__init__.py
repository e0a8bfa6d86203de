"""The robot: its parameters (``params``, the TOML file), kinematics and analytic IK
(``kinematics``), the reduced lumped model of eqs. (12)-(16) (``reduced``, with the chain rule
in ``symbolic``, the beams' out-of-plane compliance in ``lateral``, the bending stress of eq. (34)
in ``stress``), the MJCF robot (``mjcf``) and its statics (``statics``), the identification of
K (``identify``), the beam validation (``validate``) and the parameter sampling of the mismatch
studies (``sampling``).
"""
