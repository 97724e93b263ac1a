"""Unit slips are refused at the library's edges (issue 25, item 1): ``fragmodel mass-props`` and
a TOML ``[fragment]``, with a one-line message that names the likely unit, unless overridden.

The two slips of the finding are the bundled example (a 44 mm, 45 g steel fragment whose STL is in
millimetres): read as metres it is a 45,000-tonne, 44 m "fragment"; with its density typed in
g/cm^3 (7.8) it is a 0.045 g steel part. Both passed silently before this change (exit 0).
"""

from __future__ import annotations

import json

import pytest

from fragmodel.cli import main
from fragmodel.flight import toml as fc
from fragmodel.geometry import STEEL_DENSITY_KG_M3, example_fragment_path
from fragmodel.geometry.plausibility import (
    DENSITY_RANGE_KG_M3,
    LENGTH_RANGE_M,
    MASS_RANGE_KG,
    MATERIALS,
    ImplausibleFragment,
    check_fragment,
    material_density,
)

EXAMPLE = str(example_fragment_path())


def test_steel_is_the_reports_and_the_librarys_default():
    # the report's section 5 fragment is steel of 7,800 kg/m^3; one table for the whole project
    assert MATERIALS["steel"] == 7800.0 == STEEL_DENSITY_KG_M3
    assert material_density(" Stainless-Steel ") == MATERIALS["stainless_steel"]
    assert material_density("unobtainium") is None and material_density(None) is None


@pytest.mark.parametrize(
    "kwargs, field, words",
    [
        # the metre slip: L = 44 m, m = 4.5e7 kg; the message names the file's real unit
        (dict(mass_kg=4.5e7, characteristic_length_m=44.0, density_kg_m3=7800.0, length_unit="m"),
         "length_unit", ["44 m", "look like mm", "4.5e+07 kg"]),
        # the g/cm^3 slip
        (dict(density_kg_m3=7.8), "density_kg_m3", ["7.8 kg/m^3", "g/cm^3", "7800 kg/m^3"]),
        # lb/in^3 (steel is 0.282 lb/in^3)
        (dict(density_kg_m3=0.282), "density_kg_m3", ["lb/in^3"]),
        # a density that fits no solid but fits the wrong named material
        (dict(density_kg_m3=2700.0, material="steel"), "density_kg_m3", ["does not match steel", "7800"]),
        # a 44 um "fragment" (a micrometre mesh, or a metre mesh scaled twice)
        (dict(characteristic_length_m=4.4e-5, length_unit="mm"), "length_unit", ["4.4e-05 m"]),
        (dict(mass_kg=1e-8), "mass_kg", ["1e-08 kg"]),
    ],
)
def test_implausible_values_are_refused_with_the_likely_unit(kwargs, field, words):
    with pytest.raises(ImplausibleFragment) as info:
        check_fragment(**kwargs)
    msg = str(info.value)
    assert info.value.field == field
    assert "\n" not in msg and "allow-implausible" in msg
    for w in words:
        assert w in msg, (w, msg)
    check_fragment(**kwargs, allow_implausible=True)  # the explicit override


@pytest.mark.parametrize("density", [DENSITY_RANGE_KG_M3[0], DENSITY_RANGE_KG_M3[1], 7800.0, 19300.0])
def test_ordinary_and_edge_values_pass(density):
    check_fragment(mass_kg=MASS_RANGE_KG[0], characteristic_length_m=LENGTH_RANGE_M[1], density_kg_m3=density)
    check_fragment(mass_kg=MASS_RANGE_KG[1], characteristic_length_m=LENGTH_RANGE_M[0])
    check_fragment(density_kg_m3=7850.0, material="steel")  # mild steel is steel within 25 %


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--density", "7800", "--length-unit", "m"], ["look like mm"]),
        (["--density", "7.8", "--length-unit", "mm"], ["g/cm^3"]),
        (["--density", "7800", "--length-unit", "mm", "--material", "aluminium"],
         ["does not match aluminium"]),
    ],
)
def test_mass_props_refuses_a_unit_slip(argv, words, capsys):
    assert main(["mass-props", EXAMPLE, *argv, "--json"]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and err.startswith("fragmodel mass-props: error: ")
    for w in words:
        assert w in err
    # the override computes what was asked, however odd
    assert main(["mass-props", EXAMPLE, *argv, "--json", "--allow-implausible"]) == 0
    assert json.loads(capsys.readouterr().out)["mass_kg"] > 0


def test_mass_props_example_as_documented(capsys):
    assert main(["mass-props", EXAMPLE, "--density", "7800", "--length-unit", "mm", "--material", "steel",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["mass_kg"] == pytest.approx(0.045, rel=1e-6)


def test_toml_fragment_refuses_a_unit_slip():
    with pytest.raises(ValueError, match=r"\[fragment\] mesh: .*look like mm"):
        fc.parse_fragment_section({"mesh": EXAMPLE, "length_unit": "m", "density_kg_m3": 7800.0})
    with pytest.raises(ValueError, match=r"\[fragment\] mesh: .*does not match tungsten"):
        fc.parse_fragment_section({"mesh": EXAMPLE, "length_unit": "mm", "density_kg_m3": 7800.0,
                                   "material": "tungsten"})
    section = {"mass_g": 45.0e6, "inertia_kg_m2": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
               "characteristic_length_m": 0.044}
    with pytest.raises(ValueError, match=r"\[fragment\]: mass 45000 kg"):
        fc.parse_fragment_section(section)
    frag = fc.parse_fragment_section({**section, "allow_implausible": True})
    assert frag.mass.mass_kg == pytest.approx(45e3)
    assert "allow_implausible" not in section  # the caller's table is not changed
    with pytest.raises(ValueError, match="allow_implausible: must be true or false"):
        fc.parse_fragment_section({**section, "allow_implausible": "yes"})


def test_hazard_shapes_refuse_a_unit_slip(tmp_path):
    import tomllib

    from fragmodel.hazard.config import parse_hazard
    from fragmodel.hazard.run import shape_fragment
    from fragmodel.schema import SchemaError

    example_toml = example_fragment_path().parents[2] / "examples" / "hazard-isotropic.toml"
    tree = tomllib.loads(example_toml.read_text())
    with pytest.raises(SchemaError, match=r"g/cm\^3") as info:
        parse_hazard({**tree, "shapes": [{"kind": "chunky", "density_kg_m3": 7.8}]})
    assert "shapes[0].density_kg_m3" in str(info.value)
    slip = {"kind": "chunky", "density_kg_m3": 7.8, "allow_implausible": True}
    cfg = parse_hazard({**tree, "shapes": [slip]})
    assert cfg.shapes[0].allow_implausible and cfg.shapes[0].to_dict()["allow_implausible"] is True
    # a study without the key keeps its description (and so its stored hash)
    assert "allow_implausible" not in parse_hazard(tree).shapes[0].to_dict()
    mesh = {"kind": "mesh", "mesh": EXAMPLE, "length_unit": "m"}
    cfg = parse_hazard({**tree, "shapes": [mesh]})
    with pytest.raises(ValueError, match="look like mm"):
        shape_fragment(cfg.shapes[0])
    cfg = parse_hazard({**tree, "shapes": [{**mesh, "allow_implausible": True}]})
    assert shape_fragment(cfg.shapes[0]).mass.characteristic_length_m == pytest.approx(44.0, rel=0.01)
