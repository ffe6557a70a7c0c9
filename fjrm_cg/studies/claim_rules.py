"""The rules that decide the claims of the paper's comparisons I-VI decided by the metrics of our runs (claims.md),
independent of how the runs were made (the main job's 10 s runs, later windows of a longer
run, the sweep's uncertain plants)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..report.document import Document, Paragraph, table

__all__ = ["CLEAR_MARGIN", "Claim", "claim_verdicts", "claims_document", "verdict_text", "format_metric"]

#: A claim "X has lower errors than Y" is supported when X is lower by more than this factor
#: on every joint: smaller differences are within what a reconstructed baseline can decide.
CLEAR_MARGIN = 1.1


@dataclass(frozen=True)
class Claim:
    """One claim: its comparison (I-VI), text, the metric that decides it, the measured values
    (text) and the verdict (None: not measurable)."""

    comparison: str
    claim: str
    metric: str
    measured: str
    ok: bool | None


def format_metric(v: float) -> str:
    """A metric value as the study's tables print it (``never`` for an infinite settle time)."""
    return f"{v:.3e}" if np.isfinite(v) else "never"


def verdict_text(ok: bool | None) -> str:
    """supported, **not supported** or not measurable."""
    return "not measurable" if ok is None else ("supported" if ok else "**not supported**")


def claim_verdicts(rows: dict[str, dict]) -> list[Claim]:
    """Every claim of comparisons I-VI that ``rows`` (run key -> :func:`run_metrics` dict) can
    decide, with its measured values and verdict (None: not measurable)."""
    def v(key: str, metric: str) -> np.ndarray:
        return np.array(rows[key][metric], dtype=float)

    def show(keys: list[str], metric: str) -> str:
        return "; ".join(f"{k}: " + ", ".join(format_metric(x) for x in rows[k][metric]) for k in keys if k in rows)

    have = lambda *ks: all(k in rows for k in ks)  # noqa: E731

    def lower(a: str, b: str, metric: str) -> bool:
        """a's metric is lower than b's by more than CLEAR_MARGIN on every joint."""
        return bool(np.all(v(a, metric) * CLEAR_MARGIN < v(b, metric)))

    def ratio(a: str, b: str, metric: str) -> str:
        return " (ratio " + ", ".join(f"{x:.3g}" for x in v(b, metric) / v(a, metric)) + ")"

    claims = []
    if have("dnismco", "lss"):
        claims.append(("I", "ISS gives faster convergence than LSS", "settle time (abs e < 1e-3 rad from then on)",
                       show(["dnismco", "lss"], "settle_time"),
                       bool(np.all(v("dnismco", "settle_time") <= v("lss", "settle_time")))))
        claims.append(("I", "ISS gives lower steady-state position errors than LSS", "tail RMS e",
                       show(["dnismco", "lss"], "tail_rms_e") + ratio("dnismco", "lss", "tail_rms_e"),
                       lower("dnismco", "lss", "tail_rms_e")))
        claims.append(("I", "ISS gives lower steady-state velocity errors than LSS", "tail RMS de",
                       show(["dnismco", "lss"], "tail_rms_de") + ratio("dnismco", "lss", "tail_rms_de"),
                       lower("dnismco", "lss", "tail_rms_de")))
    if have("dnismco", "dsc"):
        claims.append(("II", "DNISMCO has lower steady-state position and velocity errors than DSC",
                       "tail RMS e and tail RMS de", show(["dnismco", "dsc"], "tail_rms_e") + " / "
                       + show(["dnismco", "dsc"], "tail_rms_de"),
                       lower("dnismco", "dsc", "tail_rms_e") and lower("dnismco", "dsc", "tail_rms_de")))
        claims.append(("II", "DSC shows high-frequency jumps in velocity errors; DNISMCO does not",
                       "tail TV of de per second", show(["dnismco", "dsc"], "tail_tv_de_per_s"),
                       bool(np.all(v("dsc", "tail_tv_de_per_s") > v("dnismco", "tail_tv_de_per_s")))))
        claims.append(("II", "DSC torques show periodic jumps; DNISMCO torques are smooth",
                       "tail TV of tau per second", show(["dnismco", "dsc"], "tail_tv_tau_per_s"),
                       bool(np.all(v("dsc", "tail_tv_tau_per_s") > v("dnismco", "tail_tv_tau_per_s")))))
        claims.append(("II", "DSC's jumps come from singularities of multiple differentiation",
                       "(a cause, not a measured quantity)", "-", None))
    if have("dnismco", "nn_tsmd", "nnc"):
        claims.append(("III", "NN-TSMD shows periodic sudden jumps, more pronounced in velocity tracking",
                       "tail TV of de and of tau per second", show(["dnismco", "nn_tsmd"], "tail_tv_de_per_s") + " / "
                       + show(["dnismco", "nn_tsmd"], "tail_tv_tau_per_s"),
                       bool(np.all(v("nn_tsmd", "tail_tv_de_per_s") > v("dnismco", "tail_tv_de_per_s"))
                            and np.all(v("nn_tsmd", "tail_tv_tau_per_s") > v("dnismco", "tail_tv_tau_per_s")))))
        claims.append(("III", "NNC has larger steady-state position and velocity errors than DNISMCO",
                       "tail RMS e and tail RMS de", show(["dnismco", "nnc"], "tail_rms_e") + " / "
                       + show(["dnismco", "nnc"], "tail_rms_de"),
                       lower("dnismco", "nnc", "tail_rms_e") and lower("dnismco", "nnc", "tail_rms_de")))
    if have("dnismco", "snnc"):
        claims.append(("IV", "SNNC's position errors stay below zero rather than periodically crossing it "
                       "as DNISMCO's do", "share of the tail with e < 0; zero crossings in the tail",
                       "negative share " + show(["snnc", "dnismco"], "tail_negative_share") + "; crossings "
                       + show(["snnc", "dnismco"], "tail_zero_crossings"),
                       bool(np.all(v("snnc", "tail_negative_share") > 0.99)
                            and np.all(v("dnismco", "tail_zero_crossings") > 0))))
        claims.append(("IV", "SNNC tracks less precisely than DNISMCO", "tail RMS e",
                       show(["dnismco", "snnc"], "tail_rms_e") + ratio("dnismco", "snnc", "tail_rms_e"),
                       lower("dnismco", "snnc", "tail_rms_e")))
    if have("dnismco", "table1-first", "table1-second"):
        keys = ["dnismco", "table1-first", "table1-second"]
        rms = [v(k, "tail_rms_e")[0] for k in keys]
        claims.append(("V", "With the gains lowered twice, position errors stay of the same order of magnitude",
                       "tail RMS e joint 1, max/min over the three sets", show(keys, "tail_rms_e"),
                       bool(max(rms) / min(rms) < 10)))
        claims.append(("V", "Higher gains give lower steady-state errors", "tail RMS e joint 1 decreasing with the gains",
                       show(keys, "tail_rms_e"), bool(rms[0] < rms[1] < rms[2])))
        st = [v(k, "settle_time")[0] for k in keys]
        claims.append(("V", "Higher gains give faster convergence", "settle time joint 1 decreasing with the gains",
                       show(keys, "settle_time"), bool(st[0] <= st[1] <= st[2])))
    if have("dnismco", "table2-first", "table2-second"):
        keys = ["dnismco", "table2-first", "table2-second"]
        mx = [v(k, "tail_max_abs_e")[0] for k in keys]
        rms = [v(k, "tail_rms_e")[0] for k in keys]
        claims.append(("VI", "Changing the RBFNN parameters has no significant effect (curves overlap at 1e-4)",
                       "tail max abs e joint 1 of all three sets below 1e-4 rad and within a factor 2",
                       show(keys, "tail_max_abs_e"), bool(max(mx) < 1e-4 and max(mx) / min(mx) < 2)))
        claims.append(("VI", "The original RBFNN setting gives the best results", "smallest tail RMS e joint 1",
                       show(keys, "tail_rms_e"), bool(rms[0] <= min(rms))))
    return [Claim(*c) for c in claims]


def claims_document(claims: list[Claim]) -> Document:
    """claims.md: the table of :func:`claim_verdicts`."""
    intro = Paragraph(text="Baselines are reconstructions (see the README); a verdict is about this reconstruction. "
                           f"\"Lower errors\" claims need a factor of more than {CLEAR_MARGIN:g} on every joint; "
                           "ordering claims need a strict order. Two values: joints 1, 2.")
    rows = [(c.comparison, c.claim, c.metric, c.measured, verdict_text(c.ok)) for c in claims]
    return Document(title="Claims of Section 4 against our runs",
                    blocks=(intro, table(("comparison", "claim", "metric", "measured", "verdict"), rows)))
