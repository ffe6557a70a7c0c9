"""Which inputs of an SX Function every non-finite value reaches a checked output from: the
analysis behind the module's reduced input checks (docs/c-module.md "Which values are checked";
issue 35 item 1).

Under IEEE 754 arithmetic (no value-changing flag) a NaN or an infinity in an operand of
``+``, ``-`` or ``*`` always gives a NaN or an infinity (Inf - Inf and Inf * 0 are NaN, NaN
with anything is NaN), and so does one in the numerator of ``/``, in the argument of ``-x``,
``x*x``, ``2x``, ``fabs`` and ``sqrt``.  An input element reaches an output *surely* when a
chain of such operand positions leads from it to the output: then whatever the other inputs
are, a non-finite value of that element makes the output non-finite, and the output's own
finiteness check catches it.  Every other operation can hide one (``fmin``/``fmax`` return the
other operand of a NaN, ``x / Inf`` is 0, ``exp(-Inf)`` is 0, a comparison or a switch
selects), so an element that reaches no checked output surely must be checked before the call.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

from .errors import CodegenError

__all__ = ["PROPAGATING", "surely_exposed"]

#: The operations whose result is NaN or infinite whenever the operand at one of the listed
#: positions is (IEEE 754; docs/c-module.md "Which values are checked"): the operand positions.
PROPAGATING: dict[int, tuple[int, ...]] = {
    ca.OP_ADD: (0, 1), ca.OP_SUB: (0, 1), ca.OP_MUL: (0, 1),
    ca.OP_DIV: (0,),                       # x / Inf is 0: the divisor hides an infinity
    ca.OP_NEG: (0,), ca.OP_SQ: (0,), ca.OP_TWICE: (0,), ca.OP_FABS: (0,), ca.OP_SQRT: (0,),
    ca.OP_ASSIGN: (0,),
}


def surely_exposed(f: ca.Function, checked: Sequence[int]) -> list[np.ndarray]:
    """Per input of ``f``, the elements whose non-finite value surely makes an output in
    ``checked`` non-finite, for any values of the other inputs.

    Parameters
    ----------
    f : casadi.Function
        An SX Function with dense inputs.
    checked : sequence of int
        The indices of the outputs whose every element is checked for finiteness.

    Returns
    -------
    list of numpy.ndarray of bool, one per input, shape (numel of the input,)
        True where a chain of :data:`PROPAGATING` operand positions leads from the element to
        an element of a checked output; False where a non-finite value may be hidden.
    """
    if not f.is_a("SXFunction"):
        raise CodegenError(f"surely_exposed: {f.name()} is not an SX Function")
    sizes = [f.nnz_in(i) for i in range(f.n_in())]
    if any(f.nnz_in(i) != f.numel_in(i) for i in range(f.n_in())):
        raise CodegenError(f"surely_exposed: {f.name()} has a sparse input")
    base = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
    want = set(int(k) for k in checked)
    work: dict[int, int] = {}      # work slot -> bit set of the input elements it surely carries
    reached = 0
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        if op == ca.OP_INPUT:
            i, nz = f.instruction_input(k)
            work[f.instruction_output(k)[0]] = 1 << int(base[i] + nz)
        elif op == ca.OP_OUTPUT:
            if f.instruction_output(k)[0] in want:
                reached |= work.get(f.instruction_input(k)[0], 0)
        else:
            slots = f.instruction_input(k)
            bits = 0
            for pos in PROPAGATING.get(op, ()):
                bits |= work.get(slots[pos], 0)
            work[f.instruction_output(k)[0]] = bits
    flat = np.array([(reached >> j) & 1 for j in range(int(base[-1]))], dtype=bool)
    return [flat[base[i]:base[i + 1]] for i in range(len(sizes))]
