"""Calling a compiled function from the flight loop without numba's per-call dispatch.

numba's dispatcher works out the type of every argument on every call before it runs the same compiled
code again: about 0.6 us for position_step's 13 arguments and more for run_between_sensing's 35, at
thousands of calls per simulated minute. The flight loop's calls never change their argument types
(arrays allocated once with fixed dtypes, floats, ints, bools), so after the first call, which goes
through the dispatcher (and compiles or loads from the cache), a FastCall calls the compiled entry point
for those types directly. Results are the same compiled code's, to the bit.
"""

from __future__ import annotations

from typing import Any


class FastCall:
    __slots__ = ("dispatcher", "call")

    def __init__(self, dispatcher: Any):
        self.dispatcher = dispatcher
        self.call = self._first

    def _first(self, *args: Any) -> Any:
        d = self.dispatcher
        out = d(*args)
        cres = d.overloads.get(tuple(d.typeof_pyval(a) for a in args))
        if cres is not None:  # (else the dispatcher stays: it knows what it compiled)
            self.call = cres.entry_point
        return out

    def __call__(self, *args: Any) -> Any:
        try:
            return self.call(*args)
        except TypeError:  # an argument of another type than the first call's: unboxing refused it
            self.call = self.dispatcher  # (nothing ran; from now on the dispatcher picks per call)
            return self.dispatcher(*args)
