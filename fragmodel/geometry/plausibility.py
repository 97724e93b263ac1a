"""Materials and the plausibility of a fragment's size, mass and density (unit slips).

A unit slip gives numbers that look fine and are not: a millimetre mesh read as metres makes a
45,000-tonne, 44 m "fragment"; a density typed in g/cm^3 (``7.8``) makes a 0.045 g steel part.
:func:`check_fragment` refuses values outside the documented ranges below, with a one-line
message that names the quantity, the value and the likely unit. Every edge that takes a
fragment (``fragmodel mass-props``, ``POST /fragments``, ``fragcat submit``) applies the same
rule and the same explicit override (``--allow-implausible`` / ``allow_implausible``).

The ranges are for fragments of munitions and of their cases, deliberately wide: a fragment
from a few milligrams to a tonne, from 0.1 mm to 5 m, of a solid from magnesium to tungsten
(and osmium). :data:`MATERIALS` is the one materials table of the project (library, service,
manifests): a named material's density must lie within :data:`MATERIAL_TOLERANCE` of its entry.
"""

from __future__ import annotations

import math

__all__ = [
    "MATERIALS",
    "MATERIAL_TOLERANCE",
    "DENSITY_RANGE_KG_M3",
    "MASS_RANGE_KG",
    "LENGTH_RANGE_M",
    "ImplausibleFragment",
    "check_fragment",
    "check_loaded",
    "material_density",
]

#: Densities of named materials, kg/m^3 (room-temperature handbook values). Steel is the
#: report's 7,800 kg/m^3 (section 5); the project's default density is ``MATERIALS["steel"]``.
MATERIALS: dict[str, float] = {
    "steel": 7800.0,
    "mild_steel": 7850.0,
    "stainless_steel": 8000.0,
    "iron": 7870.0,
    "aluminium": 2700.0,
    "aluminum": 2700.0,
    "copper": 8960.0,
    "brass": 8500.0,
    "titanium": 4510.0,
    "tungsten": 19300.0,
    "lead": 11340.0,
}
#: relative difference allowed between a given density and its named material's entry (alloys,
#: porosity, heavy-metal mixes stay inside; a g/cm^3 or lb/in^3 slip is a factor 1000 or 27.7)
MATERIAL_TOLERANCE = 0.25
#: densities of solids a fragment can be made of, kg/m^3 (magnesium 1740 ... osmium 22590, with margin)
DENSITY_RANGE_KG_M3 = (500.0, 25_000.0)
#: masses of a fragment, kg (1 mg ... 1 t)
MASS_RANGE_KG = (1e-6, 1000.0)
#: characteristic lengths L (longest side of the minimum-volume bounding box), m (0.1 mm ... 5 m)
LENGTH_RANGE_M = (1e-4, 5.0)

#: metres per unit of the mesh length units, for the suggestions
_UNITS_M = {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "in": 0.0254}
#: the size a suggestion aims for: the middle of the common fragment sizes (1 mm ... 0.3 m)
_TYPICAL_LENGTH_M = (1e-3, 0.3)


class ImplausibleFragment(ValueError):
    """A fragment whose mass, size or density is outside the plausible ranges (likely a unit slip).

    ``problems`` holds one line per quantity; ``field`` names the first offending input
    (``density_kg_m3``, ``length_unit``, ``mass_kg`` or ``characteristic_length_m``)."""

    def __init__(self, problems: list[tuple[str, str]]) -> None:
        self.problems = [msg for _, msg in problems]
        self.field = problems[0][0]
        super().__init__(
            "; ".join(self.problems)
            + " (if the fragment really is this, pass the explicit override: --allow-implausible on"
            " the command line, allow_implausible=true in the API or the manifest)"
        )


def material_density(material: str | None) -> float | None:
    """The table's density of ``material`` (kg/m^3; case, spaces and hyphens ignored), else None."""
    if not material:
        return None
    return MATERIALS.get(material.strip().lower().replace(" ", "_").replace("-", "_"))


def _fmt(x: float) -> str:
    """Three significant digits without needless exponents: 7800, 25000, 0.0001, 4.5e+07."""
    return f"{float(f'{x:.3g}'):.6g}"


def _length_suggestion(length_m: float, length_unit: str | None) -> str:
    """'the coordinates look like mm (L would be 44 mm)' when another unit makes L typical."""
    if length_unit is None or length_unit not in _UNITS_M:
        return ""
    raw = length_m / _UNITS_M[length_unit]  # L in the file's own numbers
    lo, hi = _TYPICAL_LENGTH_M
    for unit in ("mm", "cm", "in", "m"):
        if unit != length_unit and lo <= raw * _UNITS_M[unit] <= hi:
            return f"; the coordinates look like {unit}, not {length_unit} (L would be {_fmt(raw)} {unit})"
    return ""


def _density_suggestion(density: float) -> str:
    lo, hi = DENSITY_RANGE_KG_M3
    if lo <= density * 1000.0 <= hi:
        return f"; it looks like g/cm^3: {_fmt(density)} g/cm^3 = {_fmt(density * 1000.0)} kg/m^3"
    if lo <= density * 27_679.9 <= hi:
        return f"; it looks like lb/in^3: {_fmt(density)} lb/in^3 = {_fmt(density * 27_679.9)} kg/m^3"
    if lo <= density / 1000.0 <= hi:
        return f"; it looks like g/m^3 or mg/cm^3: {_fmt(density)} of those = {_fmt(density / 1000.0)} kg/m^3"
    return ""


def check_fragment(
    *,
    mass_kg: float | None = None,
    characteristic_length_m: float | None = None,
    density_kg_m3: float | None = None,
    material: str | None = None,
    length_unit: str | None = None,
    allow_implausible: bool = False,
) -> None:
    """Raise :class:`ImplausibleFragment` if any given quantity is outside its plausible range.

    ``length_unit`` (the mesh file's unit, when the length came from a mesh) lets the message
    suggest the unit that makes the fragment ordinary. Quantities given as None are not checked;
    ``allow_implausible`` turns the check off (the explicit override)."""
    if allow_implausible:
        return
    problems: list[tuple[str, str]] = []
    if density_kg_m3 is not None and math.isfinite(density_kg_m3):
        lo, hi = DENSITY_RANGE_KG_M3
        known = material_density(material)
        if not lo <= density_kg_m3 <= hi:
            problems.append((
                "density_kg_m3",
                f"density {_fmt(density_kg_m3)} kg/m^3 is outside {_fmt(lo)}..{_fmt(hi)} kg/m^3"
                + _density_suggestion(density_kg_m3),
            ))
        elif known is not None and abs(density_kg_m3 / known - 1.0) > MATERIAL_TOLERANCE:
            problems.append((
                "density_kg_m3",
                f"density {_fmt(density_kg_m3)} kg/m^3 does not match {material} ({_fmt(known)} kg/m^3,"
                f" within {MATERIAL_TOLERANCE:.0%})",
            ))
    if characteristic_length_m is not None and math.isfinite(characteristic_length_m):
        lo, hi = LENGTH_RANGE_M
        if not lo <= characteristic_length_m <= hi:
            problems.append((
                "length_unit" if length_unit else "characteristic_length_m",
                f"characteristic length {_fmt(characteristic_length_m)} m is outside {_fmt(lo)}..{_fmt(hi)} m"
                + _length_suggestion(characteristic_length_m, length_unit),
            ))
    if mass_kg is not None and math.isfinite(mass_kg):
        lo, hi = MASS_RANGE_KG
        if not lo <= mass_kg <= hi:
            problems.append(("mass_kg", f"mass {_fmt(mass_kg)} kg is outside {_fmt(lo)}..{_fmt(hi)} kg"))
    if problems:
        raise ImplausibleFragment(problems)


def check_loaded(fragment, *, length_unit: str | None = None, material: str | None = None,
                 allow_implausible: bool = False) -> None:
    """:func:`check_fragment` on a :class:`~fragmodel.geometry.Fragment` (its mass, L and density)."""
    check_fragment(
        mass_kg=fragment.mass.mass_kg,
        characteristic_length_m=fragment.mass.characteristic_length_m,
        density_kg_m3=fragment.density_kg_m3,
        material=material,
        length_unit=length_unit,
        allow_implausible=allow_implausible,
    )
