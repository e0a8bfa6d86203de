"""Controllers: PD, flatness-based feed-forward and the 2-DOF feedback of eq. (17)."""
