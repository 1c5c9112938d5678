"""The calling convention of the FMU binary's compiled steps, for numba ``cfunc``s
(fmu_src/c/fmi2_instance.h, NativeStep; docs/FMU.md, "Compiled steps"): the signature, the
return codes, the slots of the value buffer's control array and pointers from the addresses a
step's int64 context holds.  Shared by the clutch's step (``fmu_step``) and the drivetrain's
(``shaft_kernel``).

    int32 step(double t, double h, const int64* context, double* values, int64* control)

h = 0 asks for a refresh of the outputs after a set instead of a step.
"""

from __future__ import annotations

import math

from numba import njit, types
from numba.core.extending import intrinsic

#: taken, or not (the model as before the call).  Never 0: a cfunc whose code raised returns 0.
TAKEN, FALLBACK = 1, 2
#: control slots (fmu_src/wetclutch_fmu_common.py declares the same for the slaves)
(CONTROL_VALID, CONTROL_SET_OK, CONTROL_PENDING, CONTROL_REFRESHES, CONTROL_NATIVE,
 CONTROL_NATIVE_STEPS, CONTROL_NATIVE_BUSY) = range(7)
N_CONTROL = 7
SIGNATURE = types.int32(types.float64, types.float64, types.CPointer(types.int64),
                        types.CPointer(types.float64), types.CPointer(types.int64))

#: the helpers below run inside the steps: compiled into their callers' cache (numba's cache
#: of a function holds the code of what it calls), no exceptions (a cfunc cannot raise)
_INNER = {"cache": False, "error_model": "numpy"}


@njit(**_INNER)
def steppable(t, h, t_now, time_rtol):
    """Whether a compiled step may take fmi2DoStep(t, h) of an FMU at time ``t_now``: ``h`` is
    finite and > 0 and ``t`` is the FMU's time within ``time_rtol`` (relative, at least
    absolute).  False for any NaN: the step goes to Python, which says what is wrong."""
    return (h > 0.0 and h < math.inf) and abs(t - t_now) <= time_rtol * max(1.0, abs(t_now))


@njit(**_INNER)
def commit_step(control, refresh):
    """The end of a step taken (or a refresh, ``refresh`` True): the pending inputs are
    applied, the buffer's outputs are valid, the refresh or step is counted; answers
    :data:`TAKEN`.  ``control``: the step's control array (at least :data:`N_CONTROL`)."""
    control[CONTROL_PENDING] = 0
    control[CONTROL_VALID] = 1
    if refresh:
        control[CONTROL_REFRESHES] += 1
    else:
        control[CONTROL_NATIVE_STEPS] += 1
    return TAKEN


def _pointer_from_address(dtype):
    """A numba intrinsic turning an int64 address into a pointer to ``dtype``."""
    @intrinsic
    def cast(typingctx, address):
        sig = types.CPointer(dtype)(types.int64)

        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], context.get_value_type(signature.return_type))

        return sig, codegen

    return cast


#: the int64 address of a numpy array's data as a float64 / int64 pointer (for ``carray``)
as_f64_pointer = _pointer_from_address(types.float64)
as_i64_pointer = _pointer_from_address(types.int64)
