"""How the verdicts depend on the reading of the uncertain conditions (issue 11): each
alternative reading of :data:`~verification.conditions.ALTERNATIVE_READINGS` against the
reading as printed, for every gain set's verdict and for the feasibility results."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from symbolic import DnismcoGains, PlantParams

from .conditions import ALTERNATIVE_READINGS, CONDITIONS, InertiaExtremes, evaluate_conditions, with_reading
from .feasibility import FEASIBILITY_TOL, gains_from_solution, nearest_feasible

__all__ = ["ReadingSensitivity", "reading_sensitivity"]


@dataclass(frozen=True)
class ReadingSensitivity:
    """One uncertain condition under its alternative reading.

    ``verdicts`` maps each gain set to (passed as printed, passed under the alternative);
    each ``feasible_*`` is (as printed, alternative) for: every evaluable condition, every one
    but 71.1 (the conflict the report finds), and the conditions stated after the same display
    as the condition (with that display's k1 > k2/2).
    """

    key: str
    alternative: str
    why: str
    verdicts: dict[str, tuple[bool | None, bool | None]]
    feasible_all: tuple[bool, bool]
    feasible_without_71_1: tuple[bool, bool]
    same_display: tuple[str, ...]
    feasible_same_display: tuple[bool, bool]

    @property
    def changes(self) -> list[str]:
        """What the alternative reading changes, in words (empty: nothing)."""
        out = [f"the verdict for {name} ({'holds' if a else 'violated'} -> {'holds' if b else 'violated'})"
               for name, (a, b) in self.verdicts.items() if a != b]
        for label, (a, b) in (("every condition together", self.feasible_all),
                              ("every condition but 71.1", self.feasible_without_71_1),
                              (f"the conditions after the same display ({', '.join(self.same_display)})",
                               self.feasible_same_display)):
            if a != b:
                out.append(f"the feasibility of {label} ({'feasible' if a else 'infeasible'} -> "
                           f"{'feasible' if b else 'infeasible'})")
        return out

    def as_dict(self) -> dict:
        return {**asdict(self), "changes": self.changes}


def reading_sensitivity(gain_sets: dict[str, DnismcoGains], plant: PlantParams, *,
                        extremes: InertiaExtremes) -> list[ReadingSensitivity]:
    """Every alternative reading against the printed one (IPOPT searches as in the report)."""
    first = next(iter(gain_sets.values()))
    out = []
    for key, alt in ALTERNATIVE_READINGS.items():
        conds = with_reading(key)
        verdicts = {}
        for name, g in gain_sets.items():
            a = {r.key: r.passed for r in evaluate_conditions(g, plant, name, extremes=extremes)}
            b = {r.key: r.passed for r in evaluate_conditions(g, plant, name, extremes=extremes, conditions=conds)}
            verdicts[name] = (a[key], b[key])
        printed = next(c for c in CONDITIONS if c.key == key)
        group = tuple(c.key for c in CONDITIONS if c.after == printed.after and c.evaluable)

        def pair(exclude=(), keys=None) -> tuple[bool, bool]:
            # IPOPT's search is local: a reading whose search fails is also tried at the other
            # reading's solution, so that a weaker reading is never reported as the harder one.
            chosen = [tuple(c for c in cs if (keys is None or c.key in keys) and c.key not in exclude)
                      for cs in (CONDITIONS, conds)]
            found = [nearest_feasible(plant, first, extremes=extremes, conditions=cs) for cs in chosen]
            ok = [r.feasible for r in found]
            for i, j in ((0, 1), (1, 0)):
                if not ok[i] and found[j].gains is not None:
                    g = gains_from_solution(first, found[j].gains)
                    rows = evaluate_conditions(g, plant, "other reading's solution", extremes=extremes,
                                               conditions=chosen[i])
                    ok[i] = all(r.passed is not False or r.margin >= -FEASIBILITY_TOL * (1 + abs(r.lhs) + abs(r.rhs))
                                for r in rows)      # the search's own tolerance
            return ok[0], ok[1]

        out.append(ReadingSensitivity(
            key=key, alternative=alt.printed, why=alt.uncertain, verdicts=verdicts, feasible_all=pair(),
            feasible_without_71_1=pair(exclude=("71.1",)), same_display=group,
            feasible_same_display=pair(keys=group)))
    return out
