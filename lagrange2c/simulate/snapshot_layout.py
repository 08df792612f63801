"""What a snapshot records besides the particles: SWIFT's dataset names and unit
exponents, and the metadata groups (Units, HydroScheme, Policy, Parameters) that
swiftsimio and yt read.  Checked against swiftsimio 12.4 and yt 4.4.

Units: the models are dimensionless (code units).  swiftsimio and yt need a
``Units`` group of cgs conversions, so every conversion is 1 (one code unit is
written as 1 cm, 1 g, 1 s) and the ``Code`` group says so; the per-dataset
``U_L/U_M/U_t exponent`` attributes still give each field's dimension.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# snapshot key -> (SWIFT dataset name, exponents (L, M, t) as a function of the
# dimension d, description).  Exponents None: the dimension depends on the model.
FIELDS = {
    "x": ("Coordinates", lambda d: (1, 0, 0), "Positions (shifted: Header/Shift)"),
    "v": ("Velocities", lambda d: (1, 0, -1), "Velocities"),
    "a": ("Accelerations", lambda d: (1, 0, -2), "Accelerations"),
    "m": ("Masses", lambda d: (0, 1, 0), "Masses"),
    "h": ("SmoothingLengths", lambda d: (1, 0, 0),
          "Smoothing lengths h (kernel support HydroScheme/Kernel gamma times h)"),
    "rho": ("Densities", lambda d: (-d, 1, 0), "Densities (mass per d-volume)"),
    "drho_dt": ("DensityRates", lambda d: (-d, 1, -1), "Time derivatives of the density"),
    "pressure": ("Pressures", lambda d: (2 - d, 1, -2), "Pressures"),
    "u": ("InternalEnergies", lambda d: (2, 0, -2), "Specific internal energies"),
    "du_dt": ("InternalEnergyRates", lambda d: (2, 0, -3),
              "Time derivatives of the specific internal energy"),
    "sound_speed": ("SoundSpeeds", lambda d: (1, 0, -1), "Sound speeds"),
    "vsig_max": ("SignalVelocities", lambda d: (1, 0, -1), "Largest pair signal velocities"),
    "energy": ("Energies", lambda d: (2, 1, -2), "Kinetic plus internal energy of the particle"),
    "omega": ("GradHTerms", lambda d: (0, 0, 0), "grad-h correction factors Omega"),
    "alpha": ("ViscosityParameters", lambda d: (0, 0, 0),
              "Per-particle viscosity alpha (Morris-Monaghan switch): restart input"),
    "fixed": ("FixedParticles", lambda d: (0, 0, 0),
              "1 for a frozen wall particle, 0 for fluid: restart input"),
    "A": ("Entropies", None, "Entropic function A = P / rho^gamma: restart input"),
    "dA_dt": ("EntropyRates", None, "Time derivatives of the entropic function"),
}
OLD_NAMES = {"Density": "rho", "SmoothingLength": "h", "InternalEnergy": "u",
             "Pressure": "pressure"}  # this project's files before the SWIFT names
VECTORS = ("x", "v", "a")  # written with 3 columns, zero-padded below 3D
N_TYPES = 6  # GADGET's particle types; the particles are all gas (PartType0)

_SWIFT_KERNELS = {"cubic_spline": "Cubic spline (M4)", "quintic_spline": "Quintic spline (M6)",
                  "wendland_c2": "Wendland C2", "wendland_c4": "Wendland C4",
                  "wendland_c6": "Wendland C6", "gaussian": "Gaussian (truncated at q = 3)"}
UNIT_NOTE = ("code units: the model is dimensionless; the Units group's 1 cm, 1 g, 1 s, "
             "1 A, 1 K each stand for one code unit")


def fixed_bytes(text):
    """A fixed-length byte string attribute, as SWIFT and GADGET write them (yt's
    readers call .decode() on Header/Code)."""
    return np.bytes_(text.encode())


@dataclass(frozen=True)
class Layout:
    """What a run's snapshots share: its domain, kernel and scheme."""

    dimension: int
    lower: tuple | None = None  # the model's [box]; None: open boundaries
    size: tuple | None = None
    periodic: tuple | None = None
    hydro: tuple = ()  # HydroScheme attributes, (name, value) pairs

    def box(self, x):
        """(lower corner, size) of this snapshot: the model's box along periodic axes,
        on open axes the box grown to hold every particle (open ones may leave it)."""
        d = self.dimension
        lo = np.array(self.lower if self.lower else x.min(axis=0) if len(x) else np.zeros(d))
        hi = lo + (np.array(self.size) if self.size else 0.0)
        periodic = self.periodic or (False,) * d
        for k in range(d):
            if not periodic[k] and len(x):
                lo[k], hi[k] = min(lo[k], x[:, k].min()), max(hi[k], x[:, k].max())
                hi[k] += 1e-9 * max(hi[k] - lo[k], 1.0)  # the last particle inside
        size = np.where(hi > lo, hi - lo, 1.0)
        return lo, size


def layout_of(spec, dissipation=None):
    """The Layout of a model spec's snapshots (kernel, h convention, box, scheme)."""
    d, kernel, sm = spec.dimension, spec.kernel, spec.smoothing
    params = dict(spec.parameters)
    gamma = float(kernel.support)  # SWIFT's kernel_gamma: support radius H = gamma h
    hydro = [("Scheme", fixed_bytes(f"lagrange2c Lagrangian SPH ({spec.name})")),
             ("Dimension", np.array([d], np.int32)),
             ("Kernel function", fixed_bytes(_SWIFT_KERNELS.get(kernel.name, kernel.description
                                                               or kernel.name))),
             ("Kernel name (lagrange2c)", fixed_bytes(kernel.name)),
             ("Kernel gamma", np.array([gamma])),
             ("Smoothing length convention", fixed_bytes(
                 f"W(r, h) = sigma f(r/h) / h^d, zero beyond r = {gamma:g} h")),
             ("Smoothing length mode", fixed_bytes(sm.mode))]
    if sm.eta is not None:  # h = eta (m / rho)^(1/d); neighbours inside the support
        ball = {1: 2.0, 2: math.pi, 3: 4 * math.pi / 3}[d]
        hydro += [("Kernel eta", np.array([float(sm.eta)])),
                  ("Kernel target N_ngb", np.array([ball * (gamma * float(sm.eta)) ** d])),
                  ("Smoothing length tolerance", np.array([float(sm.tolerance)]))]
    if "gamma" in params:
        hydro.append(("Adiabatic index", np.array([float(params["gamma"])])))
    if dissipation is not None:
        for name in ("viscosity_alpha", "viscosity_beta", "conductivity_alpha",
                     "switch_alpha_min", "switch_alpha_max"):
            value = getattr(dissipation, name)
            if value is not None:
                hydro.append((name.replace("_", " ").capitalize(), np.array([float(value)])))
    box = spec.box
    return Layout(d, tuple(map(float, box.lower)) if box else None,
                  tuple(map(float, box.size)) if box else None,
                  tuple(map(bool, box.periodic)) if box else None, tuple(hydro))


def unit_attributes(key, d, description=None):
    """The attributes swiftsimio reads from each dataset (units, cosmology factors)."""
    _, exponents, text = FIELDS.get(key, (None, None, description or key))
    known = exponents is not None
    length, mass, time = exponents(d) if known else (0, 0, 0)
    if not known:
        text += " (code units; its dimension depends on the model: exponents not given)"
    return {"Description": fixed_bytes(text),
            "U_L exponent": np.array([float(length)]), "U_M exponent": np.array([float(mass)]),
            "U_t exponent": np.array([float(time)]), "U_I exponent": np.array([0.0]),
            "U_T exponent": np.array([0.0]),
            "a-scale exponent": np.array([0.0]), "h-scale exponent": np.array([0.0]),
            "Conversion factor to CGS (not including cosmological corrections)":
                np.array([1.0]),
            "Conversion factor to physical CGS (including cosmological corrections)":
                np.array([1.0]),
            "Value stored as physical": np.array([1], np.int32),
            "Property can be converted to comoving": np.array([0], np.int32)}


def metadata_groups(f, layout: Layout, version):
    """The groups besides Header and PartType0 that the readers need."""
    units = f.create_group("Units")
    for name in ("mass", "length", "time", "current", "temperature"):
        short = {"mass": "M", "length": "L", "time": "t", "current": "I", "temperature": "T"}
        units.attrs[f"Unit {name} in cgs (U_{short[name]})"] = np.array([1.0])
    code = f.create_group("Code")
    code.attrs["Code"] = fixed_bytes("lagrange2c")
    code.attrs["Version"] = fixed_bytes(version)
    code.attrs["Units"] = fixed_bytes(UNIT_NOTE)
    hydro = f.create_group("HydroScheme")
    for name, value in layout.hydro:
        hydro.attrs[name] = value
    f.create_group("SubgridScheme")  # empty: yt's SWIFT reader opens it
    policy = f.create_group("Policy")  # yt's SWIFT reader asks whether it is cosmological
    for name, on in (("cosmological integration", 0), ("hydro", 1), ("self gravity", 0)):
        policy.attrs[name] = np.int32(on)
    params = f.create_group("Parameters")  # SWIFT's parameter file: all axes periodic or none
    periodic = layout.periodic or (False,) * layout.dimension
    params.attrs["InitialConditions:periodic"] = fixed_bytes("1" if all(periodic) else "0")
    params.attrs["Box:periodic (lagrange2c, per axis)"] = fixed_bytes(
        " ".join("1" if p else "0" for p in periodic))
