"""Where an SX Function's work goes: the operations of its kernel outputs by term.

A Function lists some outputs as the kernel (what the generated step evaluates) and groups of
other outputs as terms, in an order.  Each operation of the kernel is charged to the first
term whose outputs depend on it, the rest to ``the rest``: a term's cost is what it adds to the
terms before it (shared work goes to the earliest), and the costs sum to the kernel's count.
Work on the ``hoisted`` inputs alone is left out: the generated step does it once, in prepare
(:mod:`codegen.hoist`).  Operations are SX instructions with CSE on, as
:func:`codegen.hoist.count_operations` counts them.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping, Sequence

import casadi as ca

from .errors import CodegenError
from .hoist import OP_NAMES

__all__ = ["TermCost", "REST", "DIV_BY_HOISTED", "term_costs"]

#: The name of the kernel's work no term depends on.
REST = "the rest"
#: The ``by_op`` key of the divisions whose denominator is hoisted work (a prepared-block entry) or a
#: constant:
#: a product by its reciprocal, prepared once, would do (a division is 14 cycles on a Cortex-M4F).
DIV_BY_HOISTED = "div by a prepared value or constant"
_SKIP = {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST, ca.OP_PARAMETER}


@dataclass(frozen=True)
class TermCost:
    """One term's share of the kernel: ``operations`` in all, ``by_op`` of them by CasADi op
    name (``div``, ``sqrt``, ``exp``, ... as :data:`codegen.hoist.OP_NAMES`)."""

    name: str
    operations: int
    by_op: Mapping[str, int]


def term_costs(f: ca.Function, terms: Sequence[tuple[str, Sequence[str]]], kernel: Sequence[str], *,
               hoisted: Sequence[str] = ()) -> tuple[TermCost, ...]:
    """The kernel's operations by term, in the order of ``terms``, then :data:`REST`.

    Parameters
    ----------
    f : casadi.Function
        An SX Function; build it with ``{"cse": True}`` so that shared work is one operation.
    terms : sequence of (name, output names)
        The terms in order of attribution.
    kernel : sequence of str
        The outputs the step evaluates.
    hoisted : sequence of str
        Inputs whose work alone is done once elsewhere (not counted).

    Returns
    -------
    tuple of TermCost
        One per term, then :data:`REST`; their operations sum to the kernel's.
    """
    if not f.is_a("SXFunction"):
        raise CodegenError(f"term_costs: {f.name()} is not an SX Function")
    if any(f.instruction_id(k) == ca.OP_CALL for k in range(f.n_instructions())):
        # a call writes several work slots: the walk below follows one output slot per instruction
        raise CodegenError(f"term_costs: {f.name()} calls another Function; expand it first")
    outs, ins = list(f.name_out()), list(f.name_in())
    unknown = [o for _, group in terms for o in group if o not in outs] + [o for o in kernel if o not in outs]
    if unknown or any(i not in ins for i in hoisted):
        raise CodegenError(f"term_costs: {f.name()} has no output or input {(unknown or list(hoisted))[0]!r}")
    once = {ins.index(i) for i in hoisted}
    term_bits = [sum(1 << outs.index(o) for o in group) for _, group in terms]
    kernel_bits = sum(1 << outs.index(o) for o in kernel)
    count = f.n_instructions()
    ops = [f.instruction_id(k) for k in range(count)]
    producer: dict[int, int] = {}           # work slot -> the instruction that last wrote it
    operands: list[list[int]] = []
    varying = [False] * count               # depends on an input that is not hoisted
    reach = [0] * count                     # bit set of the outputs that depend on the instruction
    for k, op in enumerate(ops):
        if op == ca.OP_INPUT:
            operands.append([])
            varying[k] = f.instruction_input(k)[0] not in once
        else:
            operands.append([producer[s] for s in f.instruction_input(k) if s >= 0 and s in producer])
            varying[k] = any(varying[p] for p in operands[k])
        if op == ca.OP_OUTPUT:
            reach[k] = 1 << f.instruction_output(k)[0]
        else:
            producer[f.instruction_output(k)[0]] = k
    for k in range(count - 1, -1, -1):
        for p in operands[k]:
            reach[p] |= reach[k]
    names = [name for name, _ in terms] + [REST]
    totals = {name: 0 for name in names}
    by_op: dict[str, dict[str, int]] = {name: {} for name in names}
    for k, op in enumerate(ops):
        if op in _SKIP or not varying[k] or not reach[k] & kernel_bits:
            continue
        name = next((names[i] for i, bits in enumerate(term_bits) if reach[k] & bits), REST)
        totals[name] += 1
        if op in OP_NAMES:
            by_op[name][OP_NAMES[op]] = by_op[name].get(OP_NAMES[op], 0) + 1
        if op == ca.OP_DIV and len(operands[k]) == 2 and not varying[operands[k][1]]:
            by_op[name][DIV_BY_HOISTED] = by_op[name].get(DIV_BY_HOISTED, 0) + 1
    return tuple(TermCost(name, totals[name], MappingProxyType(by_op[name])) for name in names)
