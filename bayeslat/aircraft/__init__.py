"""Aircraft data: TOML files with a unit and a source for every value, loaded to SI.

An :class:`Aircraft` holds the flight condition, mass data, geometry and the true (or
a-priori) stability and control derivatives. :class:`LateralConstants` derives the
constants k1..k11 of the paper's lateral equations from it (written out in its
docstring and in docs/model.md section 4); nothing is typed in twice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

from bayeslat.errors import AircraftError
from bayeslat.names import DERIVATIVE_NAMES, INPUT_NAMES, OUTPUT_NAMES


FT = 0.3048
SLUG = 14.593902937
LBF = 4.4482216152605
G0 = 9.80665
#: m/s per knot
KT = 1852.0 / 3600.0

# unit -> factor to SI (m, kg, s, rad, N, Pa); angles to rad.
_UNITS = {
    "-": 1.0, "": 1.0,
    "m": 1.0, "ft": FT,
    "m/s": 1.0, "ft/s": FT, "kt": KT,
    "m/s^2": 1.0, "ft/s^2": FT,
    "m^2": 1.0, "ft^2": FT**2,
    "kg": 1.0, "slug": SLUG,
    "N": 1.0, "lbf": LBF,
    "kg*m^2": 1.0, "slug*ft^2": SLUG * FT**2,
    "Pa": 1.0, "psf": LBF / FT**2,
    "rad": 1.0, "deg": math.pi / 180.0,
    "1/rad": 1.0, "1/deg": 180.0 / math.pi,
    "s": 1.0, "ms": 1e-3,
}

# quantity -> the units it may be given in (a unit of another quantity is refused).
_DIMENSIONS = {
    "length": ("m", "ft"), "speed": ("m/s", "ft/s", "kt"), "acceleration": ("m/s^2", "ft/s^2"),
    "area": ("m^2", "ft^2"), "mass": ("kg", "slug"), "force": ("N", "lbf"),
    "inertia": ("kg*m^2", "slug*ft^2"), "pressure": ("Pa", "psf"), "angle": ("rad", "deg"),
    "per angle": ("1/rad", "1/deg", "-", ""), "dimensionless": ("-", ""),
    "time": ("s", "ms"),
}

# key -> its quantity (derivatives are "per angle").
_QUANTITY = {
    "U": "speed", "qbar": "pressure", "g": "acceleration", "alpha0": "angle", "theta0": "angle",
    "mass": "mass", "weight": "force", "Ix": "inertia", "Iz": "inertia", "Ixz": "inertia",
    "S": "area", "b": "length", "cbar": "length", "c_root": "length", "c_tip": "length",
    "sweep_qc": "angle", "dihedral": "angle", "CL": "dimensionless", "CL_alpha": "per angle",
    "CL_delta_a": "per angle", "alpha_delta": "dimensionless", "x_cg_mac": "dimensionless",
    "z_cg": "length",
    "S_t": "area", "b_t": "length", "a_t": "per angle", "l_t": "length", "ybar_t": "length",
    "h_H": "length", "l_H": "length", "deps_dalpha_l": "dimensionless",
    "S_v": "area", "a_v": "per angle", "z_v": "length", "l_v": "length", "c_v": "length",
    "eta_v": "dimensionless", "buildup_y": "dimensionless", "buildup_z": "dimensionless",
    "z_w": "length", "d": "length",
    "vane_x": "length", "vane_z": "length", "accelerometer_x": "length",
    "accelerometer_z": "length",
    **{f"delay_{channel}": "time" for channel in OUTPUT_NAMES + INPUT_NAMES},
}

#: the top-level tables an aircraft file may have
SECTIONS = ("meta", "flight", "mass", "wing", "htail", "vtail", "fuselage", "derivatives",
            "estimation", "priors", "sensors")

#: the keys of a ``[priors]`` entry: a Gaussian (value, sd) and/or uniform bounds
#: (lower, upper; either side alone replaces that side of the default box), in ``unit``
PRIOR_KEYS = ("value", "sd", "lower", "upper", "unit", "source")

#: section -> key -> required: what an aircraft file must or may give (besides [meta],
#: [derivatives] and [estimation]); of mass and weight one is required
SCHEMA = {
    "flight": {"U": True, "qbar": True, "g": False, "alpha0": False, "theta0": False},
    "mass": {"mass": False, "weight": False, "Ix": True, "Iz": True, "Ixz": False},
    "wing": {"S": True, "b": True, "cbar": True, "c_root": False, "c_tip": False,
             "sweep_qc": False, "dihedral": False, "CL": False, "CL_alpha": False,
             "CL_delta_a": False, "alpha_delta": False,
             # c.g. position for the vortex geometry (bayeslat.aero.vortex, docs/vortex.md)
             "x_cg_mac": False, "z_cg": False},
    "htail": {"S_t": False, "b_t": False, "a_t": False, "l_t": False, "ybar_t": False,
              "h_H": False, "l_H": False,
              # one-panel downwash gradient at the stabilator (default: DATCOM, see
              # bayeslat.aero.indicial_exact.steady_values)
              "deps_dalpha_l": False},
    "vtail": {"S_v": False, "a_v": False, "z_v": False, "l_v": False, "c_v": False,
              "eta_v": False,
              # fin side-force build-up, the paper's Eq. 4 (bayeslat.aero.indicial)
              "buildup_y": False, "buildup_z": False},
    "fuselage": {"z_w": False, "d": False},
    # declared sensor positions and delays, each with its uncertainty sd (0: exact): the
    # diagnosis loop's base model carries them (bayeslat.model.effects.declared_sensors)
    "sensors": {"vane_x": False, "vane_z": False, "accelerometer_x": False,
                "accelerometer_z": False,
                **{f"delay_{channel}": False for channel in OUTPUT_NAMES + INPUT_NAMES}},
}


#: what the unsteady models (cases I and II) need beyond the required values: the tail,
#: wing and fuselage geometry the indicial responses are computed from
UNSTEADY_KEYS = ("S_t", "a_t", "l_t", "ybar_t", "h_H", "l_H", "S_v", "a_v", "z_v", "l_v",
                 "eta_v", "c_root", "c_tip", "x_cg_mac", "z_cg", "CL", "CL_delta_a",
                 "alpha_delta", "z_w", "d")
#: what the fin side-force build-up (the paper's Eq. 4) needs in addition
FIN_BUILDUP_KEYS = ("c_v", "buildup_y", "buildup_z")


def allowed_units(section: str, key: str) -> tuple[str, ...]:
    """The units ``[section] key`` may be given in, its SI unit first."""
    quantity = ("per angle" if section in ("derivatives", "priors")
                else _QUANTITY.get(key))
    return tuple(u for u in _DIMENSIONS.get(quantity, tuple(_UNITS)) if u)


@dataclass(frozen=True)
class Quantity:
    """A value in SI units with the unit it was given in and where it comes from; ``sd``
    its standard uncertainty in SI units when the file gave one (0: exact)."""

    value: float
    unit: str
    source: str
    sd: float | None = None


@dataclass(frozen=True)
class Aircraft:
    """An airplane and its flight condition, all values in SI units and radians.

    ``values`` maps every geometric/mass/flight key (see the TOML files) to a
    :class:`Quantity`; ``derivatives`` maps derivative names to their values.
    ``fixed`` names derivatives held at their values in estimation by default.
    """

    name: str
    description: str
    values: Mapping[str, Quantity]
    derivatives: Mapping[str, float]
    derivative_sources: Mapping[str, str] = field(default_factory=dict)
    fixed: tuple[str, ...] = ()
    path: str = ""
    #: the sections the file gave (a derivative the file does not give is 0)
    sections: tuple[str, ...] = ()
    #: ``[priors]``: derivative -> {"prior": (mean, sd)} and/or {"lower": .., "upper": ..},
    #: in 1/rad (the fields of :class:`bayeslat.model.parameters.Parameter` they set)
    priors: Mapping[str, Mapping] = field(default_factory=dict)
    prior_sources: Mapping[str, str] = field(default_factory=dict)

    def __getattr__(self, key: str) -> float:
        # Only called for attributes not found normally: geometry/flight values.
        values = object.__getattribute__(self, "values")
        if key in values:
            return values[key].value
        raise AttributeError(key)

    def has(self, key: str) -> bool:
        """Whether the file gave ``key`` (e.g. tail geometry for the unsteady model)."""
        return key in self.values

    def require(self, *keys: str, purpose: str = "this model") -> None:
        """Raise :class:`AircraftError` naming every missing value among ``keys``."""
        missing = list(dict.fromkeys(k for k in keys if k not in self.values))
        if missing:
            raise AircraftError(
                f"aircraft '{self.name}' ({self.path or 'built-in'}): missing "
                f"{', '.join(missing)}, needed for {purpose}")

    def require_section(self, section: str, purpose: str) -> None:
        """Raise :class:`AircraftError` when the file gave no ``[section]``, needed for
        ``purpose``."""
        if section not in self.sections:
            raise AircraftError(f"{self.path or self.name}: no [{section}] section, needed "
                                f"{purpose}")

    @property
    def sensors(self) -> dict[str, Quantity]:
        """The ``[sensors]`` values the file gave (positions in m, delays in s)."""
        return {k: self.values[k] for k in SCHEMA["sensors"] if k in self.values}

    @property
    def mass(self) -> float:
        """Mass in kg (from ``mass`` or ``weight``/g)."""
        values = self.values
        if "mass" in values:
            return values["mass"].value
        return values["weight"].value / G0

    @property
    def g(self) -> float:
        """Gravity in m/s^2."""
        return self.values["g"].value if "g" in self.values else G0

    def with_derivatives(self, **changes: float) -> "Aircraft":
        """A copy with some derivatives replaced."""
        unknown = set(changes) - set(DERIVATIVE_NAMES)
        if unknown:
            raise AircraftError(f"unknown derivative(s) {sorted(unknown)}; expected one of {DERIVATIVE_NAMES}")
        derivs = dict(self.derivatives)
        derivs.update({k: float(v) for k, v in changes.items()})
        return replace(self, derivatives=MappingProxyType(derivs))

    def with_values(self, **changes: float) -> "Aircraft":
        """A copy with some geometry/flight values replaced (SI units)."""
        values = dict(self.values)
        for key, v in changes.items():
            old = values.get(key)
            values[key] = Quantity(float(v), old.unit if old else "SI", "changed by the user")
        return replace(self, values=MappingProxyType(values))

    def constants(self) -> "LateralConstants":
        """The derived constants k1..k11 of the lateral equations."""
        return LateralConstants.from_aircraft(self)


@dataclass(frozen=True)
class LateralConstants:
    """Derived constants of the lateral equations (the paper's Eqs. 15-16), SI units.

    k1 = qS/(mU), k2 = qSb/(2mU^2), k3 = qSb/Ix, k4 = qSb^2/(2 Ix U), k5 = qSb/Iz,
    k6 = qSb^2/(2 Iz U), k7 = g/U, k8 = S_v/S, k9 = (S_t/S)(ybar_t/b),
    k10 = (S_v/S)(z_v/b), k11 = (S_v/S)(l_v/b). The tail constants k8..k11 are NaN when
    the aircraft file lacks tail geometry (only the quasi-steady model can use it then).
    """

    U: float
    g: float
    qbar: float
    S: float
    b: float
    mass: float
    Ix: float
    Iz: float
    Ixz: float
    alpha0: float
    theta0: float
    k1: float
    k2: float
    k3: float
    k4: float
    k5: float
    k6: float
    k7: float
    k8: float
    k9: float
    k10: float
    k11: float

    @classmethod
    def from_aircraft(cls, ac: Aircraft) -> "LateralConstants":
        v = ac.values
        U, q, S, b = ac.U, ac.qbar, ac.S, ac.b
        m, g = ac.mass, ac.g
        Ix, Iz = ac.Ix, ac.Iz
        Ixz = v["Ixz"].value if "Ixz" in v else 0.0
        nan = float("nan")

        def get(key: str) -> float:
            return v[key].value if key in v else nan

        S_v, S_t = get("S_v"), get("S_t")
        return cls(
            U=U, g=g, qbar=q, S=S, b=b, mass=m, Ix=Ix, Iz=Iz, Ixz=Ixz,
            alpha0=get("alpha0") if "alpha0" in v else 0.0,
            theta0=get("theta0") if "theta0" in v else 0.0,
            k1=q * S / (m * U),
            k2=q * S * b / (2 * m * U**2),
            k3=q * S * b / Ix,
            k4=q * S * b**2 / (2 * Ix * U),
            k5=q * S * b / Iz,
            k6=q * S * b**2 / (2 * Iz * U),
            k7=g / U,
            k8=S_v / S,
            k9=(S_t / S) * (get("ybar_t") / b),
            k10=(S_v / S) * (get("z_v") / b),
            k11=(S_v / S) * (get("l_v") / b),
        )


def builtin_aircraft() -> list[str]:
    """Names of the aircraft files shipped with the package."""
    folder = resources.files(__package__)
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def _quantity(file: str, section: str, key: str, entry: object) -> Quantity:
    if isinstance(entry, (int, float)) and not isinstance(entry, bool):
        raise AircraftError(
            f"{file}: [{section}] {key} = {entry} has no unit; write "
            f"{key} = {{value = {entry}, unit = \"...\", source = \"...\"}}")
    if not isinstance(entry, dict) or "value" not in entry:
        raise AircraftError(f"{file}: [{section}] {key} must be a table {{value, unit, source}}")
    value = entry["value"]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise AircraftError(f"{file}: [{section}] {key}: value {value!r} is not a finite number")
    unit = str(entry.get("unit", "-"))
    if unit not in _UNITS:
        raise AircraftError(
            f"{file}: [{section}] {key}: unknown unit '{unit}'; expected one of {sorted(_UNITS)}")
    quantity = ("per angle" if section in ("derivatives", "priors")
                else _QUANTITY.get(key))
    if unit not in _DIMENSIONS.get(quantity, tuple(_UNITS)):
        raise AircraftError(
            f"{file}: [{section}] {key}: unit '{unit}' is not a unit of {quantity}; expected "
            f"one of {', '.join(repr(u) for u in allowed_units(section, key))}")
    sd = entry.get("sd")
    if sd is not None and (isinstance(sd, bool) or not isinstance(sd, (int, float))
                           or not math.isfinite(sd) or sd < 0):
        raise AircraftError(f"{file}: [{section}] {key}: sd {sd!r} is not a finite number "
                            ">= 0 (in the value's unit; 0: exact)")
    return Quantity(float(value) * _UNITS[unit], unit, str(entry.get("source", "")),
                    None if sd is None else float(sd) * _UNITS[unit])


def _table(doc: Mapping, section: str, file: str) -> Mapping:
    table = doc.get(section, {})
    if not isinstance(table, dict):
        raise AircraftError(f"{file}: [{section}] must be a table, not {table!r}")
    return table


def parse_aircraft(doc: Mapping, file: str = "<memory>") -> Aircraft:
    """Build an :class:`Aircraft` from a parsed TOML document.

    Raises
    ------
    AircraftError
        Naming the file, section and key: an unknown section, key, unit or derivative, a
        unit of the wrong quantity (a speed in kg), a missing required value, a value that
        is not a finite number or, for U, qbar, S, b, cbar, Ix, Iz and the mass or weight,
        not positive.
    """
    unknown = [str(name) for name in doc if name not in SECTIONS]
    if unknown:
        raise AircraftError(f"{file}: unknown section(s) {', '.join(f'[{u}]' for u in unknown)}; "
                            f"expected {', '.join(f'[{s}]' for s in SECTIONS)}")
    meta = _table(doc, "meta", file)
    for key in ("name", "description"):
        if key in meta and not isinstance(meta[key], str):
            raise AircraftError(f"{file}: [meta] {key} = {meta[key]!r}; expected a string")
    values: dict[str, Quantity] = {}
    missing = []
    for section, keys in SCHEMA.items():
        table = _table(doc, section, file)
        for key in table:
            if key not in keys:
                raise AircraftError(
                    f"{file}: [{section}] {key}: unknown key; expected one of {sorted(keys)}")
            values[key] = _quantity(file, section, key, table[key])
            if section == "sensors" and values[key].sd is None:
                raise AircraftError(f"{file}: [sensors] {key}: give its uncertainty sd "
                                    f"(0: exact), e.g. {key} = {{value = ..., sd = ..., "
                                    f"unit = \"{allowed_units(section, key)[0]}\"}}")
        missing += [f"[{section}] {key}" for key, required in keys.items()
                    if required and key not in values]
        if section == "mass" and "mass" not in values and "weight" not in values:
            missing.append("[mass] mass or weight")
    if missing:
        raise AircraftError(f"{file}: missing {', '.join(missing)} (required; every value "
                            "{value, unit, source})")
    for key in ("U", "qbar", "S", "b", "cbar", "Ix", "Iz", "mass", "weight"):
        if key in values and values[key].value <= 0:
            raise AircraftError(f"{file}: {key} = {values[key].value} must be positive")
    derivs: dict[str, float] = {}
    sources: dict[str, str] = {}
    table = _table(doc, "derivatives", file)
    for key, entry in table.items():
        if key not in DERIVATIVE_NAMES:
            raise AircraftError(
                f"{file}: [derivatives] {key}: unknown derivative; expected one of {DERIVATIVE_NAMES}")
        if isinstance(entry, dict):
            q = _quantity(file, "derivatives", key, {"unit": "1/rad", **entry})
            derivs[key], sources[key] = q.value, q.source
        else:
            raise AircraftError(f"{file}: [derivatives] {key} must be {{value, source}}")
    for key in DERIVATIVE_NAMES:
        derivs.setdefault(key, 0.0)
        sources.setdefault(key, "not given: 0")
    estimation = _table(doc, "estimation", file)
    fixed = estimation.get("fixed", [])
    if not isinstance(fixed, list) or not all(isinstance(f, str) for f in fixed):
        raise AircraftError(f"{file}: [estimation] fixed = {fixed!r}; expected a list of "
                            "derivative names such as [\"Cyp\", \"Cyda\"]")
    fixed = tuple(fixed)
    bad = [f for f in fixed if f not in DERIVATIVE_NAMES]
    if bad:
        raise AircraftError(f"{file}: [estimation] fixed names unknown derivative(s) {bad}")
    priors, prior_sources = _priors(_table(doc, "priors", file), file)
    return Aircraft(
        name=str(meta.get("name", Path(file).stem)),
        description=str(meta.get("description", "")),
        values=MappingProxyType(values),
        derivatives=MappingProxyType(derivs),
        derivative_sources=MappingProxyType(sources),
        fixed=fixed,
        path=file,
        sections=tuple(str(name) for name in doc),
        priors=MappingProxyType(priors),
        prior_sources=MappingProxyType(prior_sources),
    )


def _priors(table: Mapping, file: str) -> tuple[dict, dict]:
    """``[priors]`` as Parameter fields in 1/rad, and the source of each."""
    priors, sources = {}, {}
    for key, entry in table.items():
        where = f"{file}: [priors] {key}"
        if key not in DERIVATIVE_NAMES:
            raise AircraftError(f"{where}: unknown derivative; expected one of "
                                f"{DERIVATIVE_NAMES}")
        if not isinstance(entry, dict) or set(entry) - set(PRIOR_KEYS):
            raise AircraftError(f"{where} must be a table with keys from "
                                f"{', '.join(PRIOR_KEYS)}, e.g. {{value = -0.2, sd = 0.05, "
                                "unit = \"1/rad\", source = \"DATCOM\"}")
        if ("value" in entry) != ("sd" in entry):
            raise AircraftError(f"{where}: a Gaussian prior needs both value and sd")
        unit = entry.get("unit", "1/rad")
        numbers = {k: _quantity(file, "priors", key, {"value": entry[k], "unit": unit}).value
                   for k in ("value", "sd", "lower", "upper") if k in entry}
        fields = {k: numbers[k] for k in ("lower", "upper") if k in numbers}
        if "value" in numbers:
            if not numbers["sd"] > 0:
                raise AircraftError(f"{where}: sd = {entry['sd']} must be positive")
            fields["prior"] = (numbers["value"], numbers["sd"])
        if not fields:
            raise AircraftError(f"{where}: give value and sd (Gaussian) and/or lower, upper")
        if "lower" in fields and "upper" in fields and not fields["lower"] < fields["upper"]:
            raise AircraftError(f"{where}: lower = {entry['lower']} must be below upper = "
                                f"{entry['upper']}")
        priors[key], sources[key] = fields, str(entry.get("source", ""))
    return priors, sources


def load_aircraft(name_or_path: str | Path) -> Aircraft:
    """Load a built-in aircraft by name (``navion``, ``navion-sweep30``) or a TOML path."""
    if isinstance(name_or_path, Aircraft):
        return name_or_path
    text_name = str(name_or_path)
    if not text_name.strip():
        raise AircraftError(f"empty aircraft name; expected a built-in aircraft "
                            f"({', '.join(builtin_aircraft())}) or a TOML path")
    if text_name in builtin_aircraft():
        ref = resources.files(__package__) / f"{text_name}.toml"
        text, file = ref.read_text(encoding="utf-8"), f"{text_name}.toml (built-in)"
    else:
        path = Path(text_name)
        if path.is_dir():
            raise AircraftError(f"{path}: is a directory; expected an aircraft TOML file")
        if path.exists() and not path.is_file():
            raise AircraftError(f"{path}: not a regular file (a FIFO, socket or device); "
                                "expected an aircraft TOML file")
        if not path.exists():
            raise AircraftError(
                f"aircraft '{text_name}': no such built-in aircraft ({', '.join(builtin_aircraft())}) "
                "and no such file")
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise AircraftError(f"{path}: cannot read aircraft file ({exc})") from None
        file = str(path)
    import tomllib  # only airplane files need the TOML parser, not every start-up

    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise AircraftError(f"{file}: not valid TOML ({exc})") from None
    return parse_aircraft(doc, file)
