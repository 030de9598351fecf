"""The cascaded controller: position -> attitude -> rate -> mixer.

Pure functions of (state, set-point, gains, integrator state, dt) on plain
floats: no I/O, no clocks, no numpy in the loops (scalar Python is faster than
numpy on 3-vectors, and these run 700 times per simulated second).
"""
