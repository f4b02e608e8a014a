"""How the compiled closed loop's step functions are compiled: ``step_kernel``.

A mission step runs a few dozen small compiled functions (the flight computer, its estimators
and monitors, the sensors, the servo chain, the plant's four Runge-Kutta stages), handing some
twenty arrays down the calls. Compiled as plain ``njit`` functions, two costs dominated the step
(measured with ``perf``, benchmarks/bench_closed_loop.py):

* numba's reference counting: every array argument, and every view of one, is counted on entry
  and exit of every call, each count a call to ``NRT_incref``/``NRT_decref``;
* the calls themselves: each array travels as seven machine words, and LLVM leaves calls to
  functions of this size in place.

``step_kernel`` compiles with numba's runtime off (``_nrt=False``: no counting, and no array may
be allocated) and asks LLVM to inline the function into its callers (``forceinline``, LLVM's
``alwaysinline``: the whole step becomes one machine function, and compiling it takes less time
than before, since no function is optimised on its own). Measured on the reference mission: 1.80
-> 1.02 us per step; the results are bit for bit the same (tests/test_compiled_loop.py).

Rules for a step kernel (numba enforces the first at compile time; tests/test_compiled_loop.py
checks the second on every step kernel's source and on the types of those a mission compiled):

* it allocates nothing: its callers pass every array it writes;
* it returns no array. Without the runtime a returned array carries no reference of its own,
  and a caller that counts references would free its argument once too often.

``_nrt`` is numba's own switch for this (numba/core/options.py; used in numba's issues, e.g.
numba/numba#2350, and stable since numba 0.19), not a documented option: pyproject.toml bounds
the numba versions this is tested on.
"""

from __future__ import annotations

from numba import njit

#: The options of every step kernel (module doc). ``error_model="numpy"``: a division by zero
#: gives inf/nan as NumPy does, with no exception path in the step.
STEP_KERNEL_OPTIONS = {"cache": True, "error_model": "numpy", "_nrt": False, "forceinline": True}


def step_kernel(fn):
    """Compile ``fn`` as a step of the closed loop (module doc); usable as a decorator and as
    ``step_kernel(python_function)`` for one source compiled beside its Python reference."""
    return njit(**STEP_KERNEL_OPTIONS)(fn)
