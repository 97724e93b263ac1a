"""Writing one rhoCentralFoam case: a stored mesh, one flow direction, one Mach number.

The mesh is never rotated: the free stream is (report eq. 3.1)
``U_inf = -U d``, ``d = (cos a cos b, sin b, sin a cos b)`` the body-axis flight direction of
(alpha, beta_E), ``U = M sqrt(gamma R T_inf)``. Mesh axes are body axes with the centre of
mass at the origin (the moment centre).

Gas (report Table 3-1): T 298 K, p 101325 Pa, R 287.097 J/(kg K), gamma 1.4, Sutherland
1.458e-6 kg/(m s K^0.5) and 110.4 K; as OpenFOAM's ``hePsiThermo`` with ``hConst`` Cp =
gamma R / (gamma - 1) = 1004.84 J/(kg K) and molWeight = 8314.47 / R = 28.9605 kg/kmol.
OpenFOAM's ``sutherland`` transport derives the conductivity by the modified Eucken
correlation, not from Pr = 0.72 (Pr = 0.72 is used for the ``const`` transport of the
inviscid model only): a heat-transfer detail that does not touch the pressure forces.

Boundary conditions
-------------------
* far field: a ``mixed`` condition for every field whose value fraction is 1 on faces whose
  outward normal points against the free stream (inflow: the free-stream value is imposed)
  and 0 elsewhere (outflow: zero gradient). Supersonic everywhere on a sphere of 4.5 L_r except
  in the wake, where extrapolation is the usual choice.
* wall: no slip (``laminar``, ``kOmegaSST``) or slip (``inviscid``), adiabatic, zero normal
  pressure gradient; for ``kOmegaSST`` wall functions (``wall_treatment="wall_functions"``)
  or a resolved sublayer (``"low_re"``, needs y+ ~ 1: prism layers).
* any other patch keeps its type from the mesh (``empty`` front/back of a 2D mesh, ``symmetryPlane``).

Start-up (what ran stably in 3D, openfoam-notes): the uniform free stream everywhere except a
cylinder of the body's radius behind the body (downstream of the centre of mass), set at rest
at the free-stream pressure and temperature by ``setFields``; first-order (upwind)
reconstruction for ``startup_flow_times`` flow-through times L_r/U, then ``reconstruction``
(the run loop rewrites ``system/fvSchemes``; OpenFOAM re-reads it).

Everything written is a function of the arguments only (numbers printed with ``repr``), so the
same inputs give byte-identical files.
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from fragmodel.aero.openfoam.mesh import FARFIELD_PATCH, WALL_PATCH, unpack_polymesh
from fragmodel.frames import flight_direction

__all__ = ["SolverSettings", "FreeStream", "free_stream", "write_case", "fv_schemes", "read_boundary",
           "farfield_inflow_fraction", "UNIVERSAL_GAS_CONSTANT"]

#: OpenFOAM's universal gas constant (J/(kmol K)) used to turn R into a molecular weight.
UNIVERSAL_GAS_CONSTANT = 8314.47

_HEADER = """FoamFile
{{
    version     2.0;
    format      ascii;
    class       {cls};
    location    "{loc}";
    object      {obj};
}}
"""


def _f(x: float) -> str:
    """A float as OpenFOAM reads it, reproducibly (shortest round-trip repr)."""
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"non-finite number {x} in a case file")
    return repr(x) if x != 0 else "0"


def _vec(v) -> str:
    return "(" + " ".join(_f(x) for x in v) + ")"


@dataclass(frozen=True)
class SolverSettings:
    """Gas, model, numerics and budget of one orientation run (SI).

    Gas (report Table 3-1)
    ----------------------
    temperature_k, pressure_pa, gas_constant_j_kg_k, gamma, prandtl, sutherland_c1,
    sutherland_c2_k; turbulence_intensity (T_u, k = 1.5 (T_u U)^2) and viscosity_ratio
    (mu_t / mu, omega = rho k / mu_t) for the free stream of ``kOmegaSST``.

    Model
    -----
    flow_model : "laminar" (Navier-Stokes, no turbulence model), "kOmegaSST" (RANS, as the
        report) or "inviscid" (Euler: mu = 0, slip wall)
    wall_treatment : "wall_functions" or "low_re" (kOmegaSST only)

    Numerics
    --------
    flux_scheme : "Kurganov" or "Tadmor" (rhoCentralFoam's central schemes)
    reconstruction : "vanLeer", "vanAlbada", "Minmod" or "upwind": the limiter after start-up
    startup_flow_times : first-order (upwind) start-up, in flow-through times L_r/U
    max_courant : float, the adjustable time step's Courant limit (0.3 in 3D, openfoam-notes)
    wake_at_rest : bool, start with the region behind the body at rest (stable 3D start-up)

    Budget and settling criterion
    -----------------------------
    The run is judged every poll from the per-step force history. With ``W =
    settle_window_flow_times * L_r / U``, let ``m1`` and ``m2`` be the time-weighted means of
    the six coefficients over ``[t - 2W, t - W]`` and ``[t - W, t]``. The run has *settled*
    when ``max_c |m2_c - m1_c| <= settle_rel_tol * |m2_F|`` (``|m2_F|``: the magnitude of the
    mean force coefficient vector, so the tolerance is relative to the aerodynamic force and
    applies the same way to small side forces and moments), ``t >= min_flow_times * L_r / U``
    and both windows lie after the start-up. The result is ``m2``. The run stops unsettled
    after ``max_steps`` steps, ``max_wall_s`` seconds or ``max_flow_times`` flow-through times.

    Defaults (5 L_r/U windows, 0.5 %, at least 30 L_r/U) are what the Mach 1.7 cylinder needed:
    its drag rose slowly from 1.31 at 10 D/U to 1.52 at 42 D/U as the wake developed, and a
    2 D/U window with 1 % passed at 8-10 D/U (docs/validation.md). Cheaper criteria (the tests'
    tiny run) risk stopping in such a transient.

    ``write_fields``: stop the solver with SIGUSR1 (``stopAtWriteNowSignal``) so that it writes
    the final fields for inspection (validation); otherwise it is stopped without writing.
    """

    temperature_k: float = 298.0
    pressure_pa: float = 101325.0
    gas_constant_j_kg_k: float = 287.097
    gamma: float = 1.4
    prandtl: float = 0.72
    sutherland_c1: float = 1.458e-6
    sutherland_c2_k: float = 110.4
    turbulence_intensity: float = 0.01
    viscosity_ratio: float = 0.1
    flow_model: str = "laminar"
    wall_treatment: str = "wall_functions"
    flux_scheme: str = "Kurganov"
    reconstruction: str = "vanLeer"
    startup_flow_times: float = 3.0
    max_courant: float = 0.3
    wake_at_rest: bool = True
    settle_window_flow_times: float = 5.0
    settle_rel_tol: float = 0.005
    min_flow_times: float = 30.0
    max_flow_times: float = 200.0
    max_steps: int = 20000
    max_wall_s: float = 3600.0
    poll_s: float = 1.0
    write_fields: bool = False

    def __post_init__(self) -> None:
        if self.flow_model not in ("laminar", "kOmegaSST", "inviscid"):
            raise ValueError(f"flow_model must be 'laminar', 'kOmegaSST' or 'inviscid', "
                             f"got {self.flow_model!r}")
        if self.wall_treatment not in ("wall_functions", "low_re"):
            raise ValueError(f"wall_treatment must be 'wall_functions' or 'low_re', "
                             f"got {self.wall_treatment!r}")
        if self.flux_scheme not in ("Kurganov", "Tadmor"):
            raise ValueError(f"flux_scheme must be 'Kurganov' or 'Tadmor', got {self.flux_scheme!r}")
        if self.reconstruction not in ("vanLeer", "vanAlbada", "Minmod", "upwind"):
            raise ValueError(f"reconstruction must be 'vanLeer', 'vanAlbada', 'Minmod' or 'upwind', "
                             f"got {self.reconstruction!r}")
        for name in ("temperature_k", "pressure_pa", "gas_constant_j_kg_k", "prandtl", "sutherland_c1",
                     "sutherland_c2_k", "turbulence_intensity", "viscosity_ratio", "max_courant",
                     "settle_window_flow_times", "settle_rel_tol", "max_flow_times", "max_wall_s", "poll_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and v > 0):
                raise ValueError(f"SolverSettings.{name} must be a positive number, got {v!r}")
        for name in ("startup_flow_times", "min_flow_times"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and v >= 0):
                raise ValueError(f"SolverSettings.{name} must be a number >= 0, got {v!r}")
        if not 1.0 < self.gamma <= 5.0 / 3.0 + 1e-12:
            raise ValueError(f"SolverSettings.gamma must be in (1, 5/3], got {self.gamma}")
        if not self.max_courant <= 1.0:
            raise ValueError(f"SolverSettings.max_courant must be <= 1, got {self.max_courant}")
        if isinstance(self.max_steps, bool) or not isinstance(self.max_steps, int) or self.max_steps < 10:
            raise ValueError(f"SolverSettings.max_steps must be an integer >= 10, got {self.max_steps!r}")

    def safer(self) -> SolverSettings:
        """The settings of the one retry after a failure: half the Courant number, first-order
        (upwind) reconstruction throughout, the wake started at rest, and twice the step budget
        (the smaller steps need more of them). First order because a Minmod retry at half the
        Courant number still diverged in its second-order phase (coarse 3 cm cube, Mach 3,
        alpha 30, beta 10; the first attempt had diverged during its upwind start-up at Co 0.3):
        the retry trades accuracy (more dissipation, recorded in the result's ``settings``) for
        the best chance to finish. Not yet shown to be enough on that case."""
        return replace(self, max_courant=0.5 * self.max_courant, reconstruction="upwind",
                       wake_at_rest=True, max_steps=2 * self.max_steps)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict | None) -> SolverSettings:
        if d is None:
            return cls()
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown solver setting(s) {unknown}; known: {sorted(known)}")
        return cls(**d)


@dataclass(frozen=True)
class FreeStream:
    """Free-stream state of one run (SI); ``velocity_m_s`` is the flow, along ``-flight_direction``."""

    mach: float
    speed_m_s: float
    velocity_m_s: tuple
    flight_direction: tuple
    density_kg_m3: float
    pressure_pa: float
    temperature_k: float
    dynamic_pressure_pa: float
    viscosity_pa_s: float
    k_m2_s2: float
    omega_1_s: float


def free_stream(alpha_deg: float, beta_deg: float, mach: float, settings: SolverSettings) -> FreeStream:
    """The free stream of eq. 3.1 for (alpha, beta_E) in degrees and the Mach number."""
    for name, v in (("alpha_deg", alpha_deg), ("beta_deg", beta_deg), ("mach", mach)):
        if isinstance(v, bool) or not isinstance(v, int | float | np.floating | np.integer) \
                or not math.isfinite(v):
            raise ValueError(f"{name} must be a finite number, got {v!r}")
    if not mach >= 1.0:
        raise ValueError(f"mach must be >= 1 (a supersonic free stream), got {mach}")
    if not -90.0 <= beta_deg <= 90.0:
        raise ValueError(f"beta_deg must be in [-90, 90], got {beta_deg}")
    s = settings
    d = flight_direction(math.radians(alpha_deg), math.radians(beta_deg))
    d[np.abs(d) < 1e-15] = 0.0
    a_inf = math.sqrt(s.gamma * s.gas_constant_j_kg_k * s.temperature_k)
    u = float(mach) * a_inf
    rho = s.pressure_pa / (s.gas_constant_j_kg_k * s.temperature_k)
    mu = s.sutherland_c1 * s.temperature_k ** 1.5 / (s.temperature_k + s.sutherland_c2_k)
    k = 1.5 * (s.turbulence_intensity * u) ** 2
    omega = rho * k / (s.viscosity_ratio * mu)
    vel = tuple(float(x) for x in (-u * d))
    return FreeStream(mach=float(mach), speed_m_s=u, velocity_m_s=vel, flight_direction=tuple(map(float, d)),
                      density_kg_m3=rho, pressure_pa=s.pressure_pa, temperature_k=s.temperature_k,
                      dynamic_pressure_pa=0.5 * rho * u * u, viscosity_pa_s=mu, k_m2_s2=k, omega_1_s=omega)


# ----------------------------------------------------------------------------- mesh reading

def read_boundary(poly_dir: Path) -> dict:
    """Patches of a polyMesh ``boundary`` file: ``{name: {"type", "nFaces", "startFace"}}`` in file order."""
    text = (Path(poly_dir) / "boundary").read_text()
    body = text[text.index("FoamFile"):]
    body = body[body.index("}") + 1:]
    patches = {}
    for m in re.finditer(r"(\w+)\s*\{([^}]*)\}", body):
        entries = dict(re.findall(r"(\w+)\s+([^;]+);", m.group(2)))
        patches[m.group(1)] = {"type": entries["type"].strip(), "nFaces": int(entries["nFaces"]),
                               "startFace": int(entries["startFace"])}
    return patches


def _list_body(path: Path) -> tuple[int, list[str]]:
    """The entries of an OpenFOAM ascii list file, one per line (points, faces)."""
    text = Path(path).read_text()
    text = text[text.index("FoamFile"):]
    text = text[text.index("}") + 1:]
    m = re.search(r"^\s*(\d+)\s*\n\s*\(\s*\n", text, re.M)
    if not m:
        raise ValueError(f"{path}: not an ascii OpenFOAM list")
    n = int(m.group(1))
    lines = text[m.end():].splitlines()
    return n, lines[:n]


def _patch_normals(poly_dir: Path, patch: str) -> np.ndarray:
    """Outward unit normals (n, 3) of a patch's faces (Newell's formula over each polygon)."""
    pts_n, pts_lines = _list_body(Path(poly_dir) / "points")
    points = np.array([ln.strip().strip("()").split() for ln in pts_lines], dtype=float)
    if points.shape != (pts_n, 3):
        raise ValueError(f"{poly_dir}/points: expected {pts_n} points, parsed {points.shape}")
    info = read_boundary(poly_dir)[patch]
    _, face_lines = _list_body(Path(poly_dir) / "faces")
    rows = face_lines[info["startFace"]:info["startFace"] + info["nFaces"]]
    normals = np.zeros((len(rows), 3))
    for k, ln in enumerate(rows):
        idx = np.array(ln[ln.index("(") + 1:ln.rindex(")")].split(), dtype=np.int64)
        p = points[idx]
        normals[k] = 0.5 * np.cross(p, np.roll(p, -1, axis=0)).sum(axis=0)
    return normals / np.linalg.norm(normals, axis=1, keepdims=True)


def farfield_inflow_fraction(normals: np.ndarray, flow_velocity) -> np.ndarray:
    """1.0 on faces whose outward normal points against the flow (``n . U < 0``: inflow), else 0.0."""
    u = np.asarray(flow_velocity, dtype=float)
    return (np.asarray(normals) @ u < 0.0).astype(float)


# ----------------------------------------------------------------------------- files

def fv_schemes(settings: SolverSettings, first_order: bool) -> str:
    """``system/fvSchemes``; ``first_order`` gives the upwind start-up reconstruction."""
    lim = "upwind" if first_order else settings.reconstruction
    limv = lim if lim == "upwind" else lim + "V"
    return _HEADER.format(cls="dictionary", loc="system", obj="fvSchemes") + f"""
fluxScheme      {settings.flux_scheme};
ddtSchemes      {{ default Euler; }}
gradSchemes     {{ default cellLimited Gauss linear 1; }}
divSchemes
{{
    default         none;
    div(tauMC)      Gauss linear;
    div(phi,k)      Gauss upwind;
    div(phi,omega)  Gauss upwind;
    div(((rho*nuEff)*dev2(T(grad(U))))) Gauss linear;
}}
laplacianSchemes {{ default Gauss linear limited corrected 0.5; }}
interpolationSchemes
{{
    default         linear;
    reconstruct(rho) {lim};
    reconstruct(U)  {limv};
    reconstruct(T)  {lim};
}}
snGradSchemes   {{ default limited corrected 0.5; }}
wallDist        {{ method meshWave; }}
"""


def _control_dict(settings: SolverSettings, fs: FreeStream, length_m: float, first_dt: float) -> str:
    t_flow = length_m / fs.speed_m_s
    end = settings.max_flow_times * t_flow
    stop_signal = "\n    stopAtWriteNowSignal     10;" if settings.write_fields else ""
    return _HEADER.format(cls="dictionary", loc="system", obj="controlDict") + f"""
application     rhoCentralFoam;
startFrom       startTime;
startTime       0;
stopAt          endTime;
endTime         {_f(end)};
deltaT          {_f(first_dt)};
writeControl    adjustableRunTime;
writeInterval   {_f(end)};
purgeWrite      1;
writeFormat     ascii;
writePrecision  8;
writeCompression off;
timeFormat      general;
timePrecision   10;
runTimeModifiable true;
adjustTimeStep  yes;
maxCo           {_f(settings.max_courant)};
maxDeltaT       {_f(t_flow)};

// the run loop rewrites fvSchemes after the start-up: notice it at once
OptimisationSwitches
{{
    fileModificationSkew    0;
    fileModificationChecking timeStamp;{stop_signal}
}}

functions
{{
    forces
    {{
        type            forces;
        libs            ("libforces.so");
        writeControl    timeStep;
        writeInterval   1;
        log             false;
        patches         ({WALL_PATCH});
        p               p;
        U               U;
        rho             rho;
        pRef            {_f(fs.pressure_pa)};
        CofR            (0 0 0);
    }}
}}
"""


def _thermo(settings: SolverSettings) -> str:
    s = settings
    mol_weight = UNIVERSAL_GAS_CONSTANT / s.gas_constant_j_kg_k
    cp = s.gamma * s.gas_constant_j_kg_k / (s.gamma - 1.0)
    if s.flow_model == "inviscid":
        transport, tdict = "const", f"mu 0; Pr {_f(s.prandtl)};"
    else:
        transport, tdict = "sutherland", f"As {_f(s.sutherland_c1)}; Ts {_f(s.sutherland_c2_k)};"
    return _HEADER.format(cls="dictionary", loc="constant", obj="thermophysicalProperties") + f"""
thermoType
{{
    type            hePsiThermo;
    mixture         pureMixture;
    transport       {transport};
    thermo          hConst;
    equationOfState perfectGas;
    specie          specie;
    energy          sensibleInternalEnergy;
}}
mixture
{{
    specie          {{ molWeight {_f(mol_weight)}; }}
    thermodynamics  {{ Cp {_f(cp)}; Hf 0; }}
    transport       {{ {tdict} }}
}}
"""


def _turbulence(settings: SolverSettings) -> str:
    head = _HEADER.format(cls="dictionary", loc="constant", obj="turbulenceProperties")
    if settings.flow_model == "kOmegaSST":
        return head + ("\nsimulationType RAS;\nRAS\n{\n    RASModel kOmegaSST;\n    turbulence on;\n"
                       "    printCoeffs off;\n}\n")
    return head + "\nsimulationType laminar;\n"


def _fv_solution() -> str:
    return _HEADER.format(cls="dictionary", loc="system", obj="fvSolution") + """
solvers
{
    "(rho|rhoU|rhoE)" { solver diagonal; }
    U { solver smoothSolver; smoother GaussSeidel; nSweeps 2; tolerance 1e-09; relTol 0.01; }
    e { $U; tolerance 1e-10; relTol 0; }
    "(k|omega)" { $U; tolerance 1e-10; relTol 0; }
}
"""


def _field(name: str, cls: str, dims: str, internal: str, patches: dict, fs_value: str, fraction: np.ndarray,
           wall: str, zero_grad: str) -> str:
    lines = [_HEADER.format(cls=cls, loc="0", obj=name), f"dimensions      {dims};",
             f"internalField   uniform {internal};", "boundaryField", "{"]
    for pname, p in patches.items():
        lines.append(f"    {pname}")
        lines.append("    {")
        if pname == FARFIELD_PATCH:
            frac = "\n".join(_f(x) for x in fraction)
            lines += ["        type            mixed;", f"        refValue        uniform {fs_value};",
                      f"        refGradient     uniform {zero_grad};",
                      f"        valueFraction   nonuniform List<scalar> {len(fraction)}\n(\n{frac}\n);",
                      f"        value           uniform {fs_value};"]
        elif pname == WALL_PATCH:
            lines += ["        " + ln for ln in wall.strip().splitlines()]
        else:
            lines.append(f"        type            {p['type']};")
        lines.append("    }")
    lines += ["}", ""]
    return "\n".join(lines)


def write_case(mesh_archive: bytes, alpha_deg: float, beta_deg: float, mach: float,
               reference_area_m2: float, reference_length_m: float, settings: SolverSettings,
               workdir: Path) -> Path:
    """Write a complete rhoCentralFoam case for one orientation and Mach number.

    Parameters
    ----------
    mesh_archive : bytes from :func:`fragmodel.aero.openfoam.mesh.mesh_fragment` (or any
        polyMesh archive with patches ``wall`` and ``farfield``, e.g. a 2D mesh whose
        front/back are ``empty``)
    alpha_deg, beta_deg : float, angle of attack and Euler sideslip (deg), eq. 3.1
    mach : float, free-stream Mach number (>= 1)
    reference_area_m2, reference_length_m : float, A_r and L_r (L_r sets the flow-through
        time used by the budget and settling criterion)
    settings : SolverSettings
    workdir : Path, where the case directory ``case`` is created (must not exist yet)

    Returns
    -------
    Path of the case directory. ``case/fragmodel_case.json`` records the inputs and the
    free stream (read back by :func:`fragmodel.aero.openfoam.run.run_orientation`).
    """
    import json

    if not isinstance(settings, SolverSettings):
        raise ValueError(f"settings must be a SolverSettings, got {type(settings).__name__}")
    for name, v in (("reference_area_m2", reference_area_m2), ("reference_length_m", reference_length_m)):
        if isinstance(v, bool) or not isinstance(v, int | float | np.floating) \
                or not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a positive number, got {v!r}")
    fs = free_stream(alpha_deg, beta_deg, mach, settings)
    case = Path(workdir) / "case"
    if case.exists():
        raise FileExistsError(f"{case} exists already: give write_case a fresh directory")
    (case / "system").mkdir(parents=True)
    (case / "0").mkdir()
    info = unpack_polymesh(mesh_archive, case)
    poly = case / "constant" / "polyMesh"
    patches = read_boundary(poly)
    for need in (WALL_PATCH, FARFIELD_PATCH):
        if need not in patches:
            raise ValueError(f"mesh archive has no '{need}' patch (patches: {sorted(patches)})")
    fraction = farfield_inflow_fraction(_patch_normals(poly, FARFIELD_PATCH), fs.velocity_m_s)

    length = float(reference_length_m)
    small = info.get("first_layer_m") or info.get("wall_spacing_m") or 0.01 * length
    first_dt = 0.1 * settings.max_courant * float(small) / (fs.speed_m_s + fs.speed_m_s / fs.mach)
    viscous = settings.flow_model != "inviscid"
    u_wall = "type noSlip;" if viscous else "type slip;"
    uinf, pinf, tinf = _vec(fs.velocity_m_s), _f(fs.pressure_pa), _f(fs.temperature_k)
    files = {
        "system/controlDict": _control_dict(settings, fs, length, first_dt),
        "system/fvSchemes": fv_schemes(settings, first_order=settings.startup_flow_times > 0),
        "system/fvSolution": _fv_solution(),
        "constant/thermophysicalProperties": _thermo(settings),
        "constant/turbulenceProperties": _turbulence(settings),
        "0/U": _field("U", "volVectorField", "[0 1 -1 0 0 0 0]", uinf, patches, uinf, fraction, u_wall,
                      "(0 0 0)"),
        "0/p": _field("p", "volScalarField", "[1 -1 -2 0 0 0 0]", pinf, patches, pinf, fraction,
                      "type zeroGradient;", "0"),
        "0/T": _field("T", "volScalarField", "[0 0 0 1 0 0 0]", tinf, patches, tinf, fraction,
                      "type zeroGradient;", "0"),
    }
    if settings.flow_model == "kOmegaSST":
        k, om = _f(fs.k_m2_s2), _f(fs.omega_1_s)
        low_re = settings.wall_treatment == "low_re"
        files["0/k"] = _field("k", "volScalarField", "[0 2 -2 0 0 0 0]", k, patches, k, fraction,
                              "type fixedValue;\nvalue uniform 1e-10;" if low_re else
                              f"type kqRWallFunction;\nvalue uniform {k};", "0")
        files["0/omega"] = _field("omega", "volScalarField", "[0 0 -1 0 0 0 0]", om, patches, om, fraction,
                                  f"type omegaWallFunction;\nvalue uniform {om};", "0")
        files["0/nut"] = _field("nut", "volScalarField", "[0 2 -1 0 0 0 0]", "0", patches, "0", fraction,
                                "type nutLowReWallFunction;\nvalue uniform 0;" if low_re else
                                "type nutkWallFunction;\nvalue uniform 0;", "0")
        files["0/alphat"] = _field("alphat", "volScalarField", "[1 -1 -1 0 0 0 0]", "0", patches, "0",
                                   fraction,
                                   "type compressible::alphatWallFunction;\nPrt 0.85;\nvalue uniform 0;",
                                   "0")
    if settings.wake_at_rest:
        r_wake = float(info.get("body_radius_m") or 0.5 * length)
        d = np.asarray(fs.flight_direction)
        p2 = -d * float(info.get("farfield_radius_m") or 4.5 * length) * 1.01
        head = _HEADER.format(cls="dictionary", loc="system", obj="setFieldsDict")
        files["system/setFieldsDict"] = head + f"""
defaultFieldValues ( volVectorFieldValue U {uinf} );
regions
(
    cylinderToCell
    {{
        p1          (0 0 0);
        p2          {_vec(p2)};
        radius      {_f(r_wake)};
        fieldValues ( volVectorFieldValue U (0 0 0) );
    }}
);
"""
    for rel, text in files.items():
        (case / rel).write_text(text)
    record = {
        "format": "fragmodel.aero.openfoam.case", "format_version": 1,
        "alpha_deg": float(alpha_deg), "beta_deg": float(beta_deg), "mach": float(mach),
        "reference_area_m2": float(reference_area_m2), "reference_length_m": length,
        "settings": settings.to_dict(), "free_stream": asdict(fs), "mesh": info,
        "flow_through_time_s": length / fs.speed_m_s,
        "farfield_inflow_faces": int(fraction.sum()), "farfield_faces": int(fraction.size),
    }
    (case / "fragmodel_case.json").write_text(json.dumps(record, sort_keys=True, indent=1))
    return case
