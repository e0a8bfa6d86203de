"""Closed-loop simulation: ``simulation.simulate`` (the cycles, the loop, the run log),
the plants (``plants``), the loop over reference and gain rows (``closed_loop``, in C:
``fastloop``), an adaptation's hand-over (``handover``), the vectors across the controller
boundary (``loop_interface``), the run log (``runlog``) and the vibration modes (``modes``).
"""
