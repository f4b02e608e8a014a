"""Borrowed array views for the compiled loops: an array without an owner record.

Numba counts the references of every array it hands down a call tree (each argument, each view,
each inlined callee), and each count is an atomic read-modify-write. In the closed loop, whose
step passes some twenty arrays through a few dozen small functions, those counts took over half
of a step (measured with ``perf``: NRT_incref/NRT_decref at the top of the profile; the plant's
RK4 step 1.07 us with them, 0.36 us without, the result bit for bit the same). A view made by
``borrowed`` has no owner (a null meminfo, as numba's ``carray`` over a raw pointer has), so the
counting on it is a null test and nothing else.

The caller guarantees the lifetime: borrow only arrays that outlive every use of the view, i.e.
the compiled function's own arguments (the caller holds them for the whole call), never an
array the function allocates itself (numba may free that after its last named use) and never
one it returns.
"""

from __future__ import annotations

from numba.core import cgutils
from numba.extending import intrinsic


@intrinsic
def borrowed(typingctx, arr):
    """A view of ``arr`` (same data, shape, strides) with no owner: see the module docstring."""

    def codegen(context, builder, sig, args):
        src = context.make_array(sig.args[0])(context, builder, args[0])
        out = context.make_array(sig.return_type)(context, builder, value=src._getvalue())
        out.meminfo = cgutils.get_null_value(out.meminfo.type)
        out.parent = cgutils.get_null_value(out.parent.type)
        return out._getvalue()

    return arr(arr), codegen
