"""One declaration per parameter: a new field reaches every derived place with no other edit."""

from __future__ import annotations

import dataclasses
import json

import pytest

from fjrm_cg.studies.cmodule import generate_controller_module
from fjrm_cg.io.scenario_file import read_record_file
from symbolic import (CONTROLLERS, HOLDS, OBSERVERS, REAL, DnismcoGains, ParameterError, ScenarioParams, Variant,
                      build_dnismco, controller_entry, declarations, dnismco_param_vector, param)
from verification.conditions import condition_inputs, evaluate_conditions


@dataclasses.dataclass(frozen=True, kw_only=True)
class GainsWithK3(DnismcoGains):
    """A test-local record: the DNISMCO gains plus a gain k3 that no law uses yet."""

    k3: float = param(REAL, 2.5, doc="a new gain k3 in (99)", unit="1/s", eq="(99)", lower=0.0, runtime=True)


def test_new_field_is_validated():
    with pytest.raises(ParameterError, match=r"GainsWithK3\.k3 = -5\.0: must be > 0"):
        GainsWithK3(**dataclasses.asdict(DnismcoGains.section4()), k3=-5.0)
    with pytest.raises(ParameterError, match=r"GainsWithK3\.k3: expected a number, got '5'"):
        GainsWithK3(**dataclasses.asdict(DnismcoGains.section4()), k3="5")


def test_new_field_reaches_layout_header_reader_and_conditions(tmp_path):
    g = GainsWithK3(**dataclasses.asdict(DnismcoGains.section4()), k3=7.0)
    # the runtime parameter vector: after the declared gains, before Ts
    layout = dnismco_param_vector(2, gains_type=GainsWithK3).layout
    names = layout.names
    assert names.index("k3") == names.index("zeta2") + 1 and names[names.index("k3") + 1] == "Ts"
    sc = dataclasses.replace(ScenarioParams.section4(), gains=g)
    c = build_dnismco(sc.nominal, g, sc.reference)
    assert c.parametric.defaults[layout.slice("k3")] == (7.0,)
    # the C header: offset, comment and default
    out = generate_controller_module(c, sc, tmp_path / "c")
    header = (out / "fjrm_dnismco.h").read_text()
    assert f"#define FJRM_DNISMCO_P_K3 {layout.slice('k3').start}  /* k3: a new gain k3 in (99) [1/s] (1 entry) */" \
        in header
    assert f"#define FJRM_DNISMCO_NP {layout.size}" in header
    manifest = json.loads((out / "manifest.json").read_text())
    assert ["k3", 1] in manifest["parameters"]["blocks"]
    # the TOML reader
    toml = tmp_path / "g.toml"
    lines = [f"{k} = {json.dumps(list(v) if isinstance(v, tuple) else v)}"
             for k, v in dataclasses.asdict(g).items() if k != "k3"]
    toml.write_text("\n".join(lines + ["k3 = 3.0"]) + "\n")
    assert read_record_file(toml, GainsWithK3, n=2).k3 == 3.0
    toml.write_text("\n".join(lines + ['k3 = "3"']) + "\n")
    with pytest.raises(ParameterError, match="k3: expected a number"):
        read_record_file(toml, GainsWithK3, n=2)
    # the gain conditions' inputs (and they still evaluate)
    assert "k3" in condition_inputs(GainsWithK3, 2)
    rows = {r.key: r for r in evaluate_conditions(g, sc.actual, "k3")}
    assert rows["28.1"].passed is True


def test_runtime_layout_is_the_declaration_order():
    runtime = [k for k, p in declarations(DnismcoGains) if p.runtime]
    names = dnismco_param_vector(2).layout.names
    assert list(names[:len(runtime)]) == runtime
    assert "nodes" not in names and "centre_span" not in names      # structural, not runtime


def test_gain_condition_takes_the_hardest_entry():
    """65.6: K2 enters with a negative sign, so its largest entry decides."""
    g = dataclasses.replace(DnismcoGains.section4(), K2=(500.0, 20000.0))
    row = {r.key: r for r in evaluate_conditions(g, ScenarioParams.section4().actual, "x")}["65.6"]
    assert row.entry == 2 and row.passed is False
    assert row.margin == pytest.approx(1 / 1e-4 - 0.5 - (1 * 35 + 20000) / 2 - (35 - 10))


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_registry_entries_build_and_describe_themselves(name, section4):
    entry = controller_entry(name)
    c = entry.build(section4)
    assert c.name == name and entry.label
    assert len(c.parametric.param_docs) == len(c.parametric.params.blocks)
    for record in entry.records:        # every runtime field of its records is a block of p
        assert {k for k, p in declarations(record) if p.runtime} <= set(c.parametric.params.names)
    assert all(h in HOLDS for h in entry.holds)
    with pytest.raises(ParameterError):
        entry.build(section4, hold="cubic")


def test_variant_takes_strategy_objects_not_strings():
    with pytest.raises(ParameterError, match="Variant.observer"):
        Variant(observer="do")
    assert set(OBSERVERS) == {"do", "none", "tsmdo"}
