"""RBFNN approximators of the unknown link terms in the DNISMCO family, as strategy objects:
the paper's C_NN (38) and G_NN (39) updated by (41)-(42), or one lumped network per joint
(SNNC)."""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

import casadi as ca

from . import blocks as B

__all__ = ["ApproximatorOutput", "Approximator", "APPROXIMATORS"]


@dataclass(frozen=True)
class ApproximatorOutput:
    """What an approximator contributes: C_NN (n, n), G_NN (n,), its terms of (49) and (45),
    and (block, decay rate, input) of each weight update."""
    C_NN: ca.SX
    G_NN: ca.SX
    model_term: ca.SX       # the RBFNN term of (49)
    model_accel: ca.SX      # the RBFNN term of the nominal acceleration (45)
    drives: tuple           # (block, decay rate, blocks.WeightDrive) of each weight update


class Approximator:
    """An RBFNN strategy of the DNISMCO family: its weight blocks and its terms of (49), (45)."""

    name = "approximator"

    def state_blocks(self, n: int, nodes: int) -> tuple[tuple[str, int], ...]:
        raise NotImplementedError

    def terms(self, x: dict, g, q: ca.SX, dq: ca.SX, dqd: ca.SX, e: ca.SX, k2_law,
              r: ca.SX, dqr: ca.SX) -> ApproximatorOutput:
        raise NotImplementedError


class _MatrixNetworks(Approximator):
    """C_NN (38) and G_NN (39), updated by (41)-(42)."""

    name = "matrices"

    def state_blocks(self, n, nodes):
        return (("W_C", n * n * nodes), ("W_G", n * nodes))

    def terms(self, x, g, q, dq, dqd, e, k2_law, r, dqr):
        n = q.numel()
        h_C = B.rbf_basis_shared(ca.vertcat(q, dq), B.rbf_nodes(g.nodes, g.centre_span), g.b)
        h_G = B.rbf_basis_shared(q, B.rbf_nodes(g.nodes, g.centre_span), g.b)
        C_NN = B.rbfnn_C_matrix(x["W_C"], h_C, n)                   # (12), (38)
        G_NN = B.rbfnn_G_vector(x["W_G"], h_G, n)                   # (13), (39)
        return ApproximatorOutput(
            C_NN=C_NN, G_NN=G_NN,
            model_term=ca.mtimes(C_NN, dqd - g.k1 * e - k2_law * x["int_e"]) + G_NN,
            model_accel=ca.mtimes(C_NN, dq) + G_NN,
            drives=(("W_C", g.gamma_C * g.eta_C, B.weight_drive_C(g.gamma_C, h_C, dqr, r)),     # (41)
                    ("W_G", g.gamma_G * g.eta_G, B.weight_drive_G(g.gamma_G, h_G, r))))         # (42)


class _SingleNetwork(Approximator):
    """SNNC: one network per joint for the lumped term, updated like (42)."""

    name = "single"

    def state_blocks(self, n, nodes):
        return (("W_S", n * nodes),)

    def terms(self, x, g, q, dq, dqd, e, k2_law, r, dqr):
        n = q.numel()
        h_S = B.rbf_basis_shared(ca.vertcat(q, dq), B.rbf_nodes(g.nodes, g.centre_span), g.b)
        F_NN = B.rbfnn_G_vector(x["W_S"], h_S, n)
        return ApproximatorOutput(C_NN=ca.SX.zeros(n, n), G_NN=F_NN, model_term=F_NN, model_accel=F_NN,
                                  drives=(("W_S", g.gamma_G * g.eta_G, B.weight_drive_G(g.gamma_G, h_S, r)),))


#: The approximators of the family, by name.
APPROXIMATORS = MappingProxyType({a.name: a for a in (_MatrixNetworks(), _SingleNetwork())})
