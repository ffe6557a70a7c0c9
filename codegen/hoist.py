"""Parameter-only work done once: split a Function ``f(..., p)`` into ``prepare(p) -> prep`` and
``fast(..., prep)`` with ``fast(..., prepare(p)) == f(..., p)`` bit for bit.

Every subexpression of ``f`` that depends on ``p`` alone (CasADi's ``extract_parametric``,
the pure symbols of ``p`` included) becomes one entry of ``prep``; ``fast`` evaluates the
rest.  Both evaluate the same IEEE operations on the same operands as ``f``, so the split
changes no bit of the result (tests/test_codegen_prepared.py).
"""

from __future__ import annotations

import casadi as ca

from .errors import CodegenError

__all__ = ["split_parametric", "count_operations", "OP_NAMES"]


def split_parametric(f: ca.Function, param: str, *, prepare_name: str, fast_name: str
                     ) -> tuple[ca.Function, ca.Function]:
    """(prepare, fast) of the SX Function ``f`` with respect to its input named ``param``.

    Parameters
    ----------
    f : casadi.Function
        An SX Function; its input ``param`` is a dense column.
    param : str
        The name of the parameter input.
    prepare_name, fast_name : str
        The names (C symbols) of the two Functions.

    Returns
    -------
    prepare : ``(param) -> prep``, prep of size (m,), m the number of extracted subexpressions.
    fast : ``f``'s inputs with ``param`` replaced by ``prep``, and ``f``'s outputs.
    """
    if not f.is_a("SXFunction"):
        raise CodegenError(f"split_parametric: {f.name()} is not an SX Function")
    names = f.name_in()
    if param not in names:
        raise CodegenError(f"split_parametric: {f.name()} has no input {param!r} (inputs: {', '.join(names)})")
    ins = f.sx_in()
    outs = f.call(ins)
    k = names.index(param)
    expr, symbols, parametric = ca.extract_parametric(outs, ins[k], {"extract_trivial": True})
    prep_sym = ca.vertcat(*symbols) if symbols else ca.SX.sym("prep", 0)
    prep_val = ca.vertcat(*parametric) if parametric else ca.SX(0, 1)
    prepare = ca.Function(prepare_name, [ins[k]], [prep_val], [param], ["prep"], {"cse": True})
    fast_ins = list(ins)
    fast_ins[k] = prep_sym
    fast = ca.Function(fast_name, fast_ins, list(expr), [n if i != k else "prep" for i, n in enumerate(names)],
                       f.name_out(), {"cse": True})
    return prepare, fast


def count_operations(f: ca.Function, *ops: int) -> dict[str, int]:
    """Operation counts of an SX Function: ``total`` (every instruction but inputs, outputs and
    constants) and the count of each op code in ``ops`` by its CasADi name (``exp``, ...)."""
    skip = {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST, ca.OP_PARAMETER}
    ids = [f.instruction_id(i) for i in range(f.n_instructions())]
    out = {"total": sum(1 for i in ids if i not in skip)}
    for op in ops:
        out[OP_NAMES.get(op, str(op))] = sum(1 for i in ids if i == op)
    return out


#: The names of the op codes counted by name (the costly ones on a microcontroller).
OP_NAMES = {ca.OP_EXP: "exp", ca.OP_EXPM1: "expm1", ca.OP_LOG: "log", ca.OP_SIN: "sin", ca.OP_COS: "cos",
             ca.OP_DIV: "div", ca.OP_SQRT: "sqrt", ca.OP_POW: "pow"}
