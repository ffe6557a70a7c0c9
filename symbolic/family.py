"""The DNISMCO family: which ingredients each controller has (:class:`Variant`), and the
layouts of its internal state, its sampled-data history and its runtime parameter vector."""

from __future__ import annotations

from dataclasses import dataclass, fields
from types import MappingProxyType

from .approximators import APPROXIMATORS, Approximator
from .controller import ParamVector, VectorLayout
from .declare import runtime_values
from .errors import ParameterError
from .observers import OBSERVERS, Observer
from .params import SAMPLE_TIME, DnismcoGains, PlantParams, ScenarioParams

__all__ = ["Variant", "VARIANTS", "DEFAULT_TS", "dnismco_layout", "dnismco_history_layout", "dnismco_param_vector",
           "dnismco_param_layout", "dnismco_param_defaults"]

#: Default controller sample time of the discrete-time update [s]: the declared default of
#: the scenario's Ts.
DEFAULT_TS: float = next(f.default for f in fields(ScenarioParams) if f.name == "Ts")


@dataclass(frozen=True, kw_only=True)
class Variant:
    """Which ingredients of DNISMCO a controller has (DNISMCO: all)."""

    name: str = "dnismco"
    integral: bool = True                                   # ISS (5)-(6); False: linear surfaces (LSS)
    observer: Observer = OBSERVERS["do"]                    # (46)-(48), none (NNC), TSMDO (NN-TSMD)
    approximator: Approximator = APPROXIMATORS["matrices"]  # C_NN, G_NN; or one network (SNNC)

    def __post_init__(self) -> None:
        if not isinstance(self.observer, Observer):
            raise ParameterError(f"Variant.observer = {self.observer!r}: must be one of OBSERVERS "
                                 f"({', '.join(OBSERVERS)})")
        if not isinstance(self.approximator, Approximator):
            raise ParameterError(f"Variant.approximator = {self.approximator!r}: must be one of APPROXIMATORS "
                                 f"({', '.join(APPROXIMATORS)})")


#: The DNISMCO family: the paper's controller and the baselines built from its blocks.
VARIANTS = MappingProxyType({
    "dnismco": Variant(),
    "lss": Variant(name="lss", integral=False),
    "nnc": Variant(name="nnc", observer=OBSERVERS["none"]),
    "nn_tsmd": Variant(name="nn_tsmd", observer=OBSERVERS["tsmdo"]),
    "snnc": Variant(name="snnc", approximator=APPROXIMATORS["single"]),
})


def dnismco_layout(n: int, nodes: int, variant: Variant | None = None) -> VectorLayout:
    """State layout for n joints and l = ``nodes`` RBF nodes (DNISMCO by default)."""
    v = variant if variant is not None else Variant()
    return VectorLayout(blocks=(("int_e", n), ("int_em", n)) + v.approximator.state_blocks(n, nodes)
                        + v.observer.state_blocks(n) + (("a", n), ("b", n)))


def dnismco_history_layout(n: int, variant: Variant | None = None) -> VectorLayout:
    """What the sampled-data controller remembers of the previous sample (after xi)."""
    v = variant if variant is not None else Variant()
    return VectorLayout(blocks=(("qmd_prev", n),) + v.observer.history_blocks(n))


def dnismco_param_vector(n: int, variant: Variant | None = None,
                         gains_type: type = DnismcoGains, plant_type: type = PlantParams) -> ParamVector:
    """Runtime parameter vector: the runtime fields of ``gains_type`` (DnismcoGains), the
    sample time Ts, the nominal plant's runtime fields (``plant_type``: PlantParams or
    ArmParams), and the observer's own parameters."""
    v = variant if variant is not None else Variant()
    parts: list[tuple[object, bool]] = [(gains_type, False), (("Ts", SAMPLE_TIME), False), (plant_type, True)]
    if v.observer.gains is not None:
        parts.append((v.observer.gains, False))
    return ParamVector.of(n, *parts)


def dnismco_param_layout(n: int, variant: Variant | None = None, gains_type: type = DnismcoGains,
                         plant_type: type = PlantParams) -> VectorLayout:
    """The blocks of :func:`dnismco_param_vector`."""
    return dnismco_param_vector(n, variant, gains_type, plant_type).layout


def dnismco_param_defaults(nominal: PlantParams, gains: DnismcoGains, Ts: float = DEFAULT_TS,
                           observer_gains: object | None = None) -> tuple[float, ...]:
    """The parameter vector for ``nominal``, ``gains``, sample time ``Ts`` [s] and the
    observer's own parameter record (NN-TSMD), in :func:`dnismco_param_vector` order."""
    out = runtime_values(gains) + [float(Ts)] + runtime_values(nominal)
    if observer_gains is not None:
        out += runtime_values(observer_gains)
    return tuple(float(v) for v in out)
