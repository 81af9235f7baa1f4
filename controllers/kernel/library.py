"""Physics-informed candidate library for SINDy, written once for NumPy, ``math`` and CasADi.

Each candidate term is a vector field f_k(x) of the canonical state x = [r, v] (see
:mod:`controllers.kernel.units`) with one scalar coefficient xi_k, so that the natural acceleration model is

    a(x) = sum_k xi_k f_k(x)                          (shared coefficients), or
    a_i(x) = sum_k xi_{k,i} f_{k,i}(x), i = x, y, z    (per-axis variant, as in the thesis's Tables 1-2).

A term's field is one Python function of the six state components and an array namespace ``xp``
(``numpy``, ``math`` or ``casadi``), so identification (NumPy over many samples), single samples
(``math``) and the recursive updates, NMPC and EKF (CasADi SX) all evaluate the *same* definition.

The built-in terms and their theoretical coefficients (canonical units, mu = 1, R in DU):

=========  =========================================================  ==================================
name       field f_k                                                   theoretical xi_k
=========  =========================================================  ==================================
gravity    r / |r|^3                                                   -1
j2         -[x(1-5z^2/r^2), y(1-5z^2/r^2), z(3-5z^2/r^2)] / r^5        1.5 J2 (R/DU)^2
drag       exp(-(h-h_ref)/H) |v_rel| v_rel, v_rel = v - w x r         -0.5 rho(h_ref) (Cd A/m) DU
j3         -[x(3z-7z^3/r^2), y(3z-7z^3/r^2), 6z^2-7z^4/r^2-0.6r^2]/r^7  2.5 J3 (R/DU)^3
dummy      (1, 1, 1)/sqrt(3), a constant field with no physics        0
=========  =========================================================  ==================================

The drag shape uses the altitude over the oblate Earth to first order in the flattening,
h = |r| - R (1 - f z^2/|r|^2), and one assumed scale height H; it is exact only for a single exponential
band, so the identified drag coefficient is the projection of the true drag onto that shape (compare with
an orbit mean, not with a pointwise value).

To add a term, write its field function and register a :class:`Term` (see :func:`default_terms`).

Time-dependent known kinematics (the time seam)
-----------------------------------------------
A field may also depend on time through kinematics the flight software knows beforehand: the rotation
angle theta(t) = theta0 + omega t of a body-fixed gravity field (a C22 term about a small body), or the Sun
direction s(t) of an SRP term. Such a term declares it with ``Term.needs_time``, a phrase naming what the
time is for, and its field takes one more trailing argument, the time ``t``:
``(x, y, z, vx, vy, vz, ctx, xp, t)``. Every evaluation entry point takes that time in **canonical units
(TU) since the library's epoch** (the instant at which the context's angles hold, e.g. theta = theta0):
``evaluate(states, times)``, ``regression_matrix(states, times)``, ``acceleration(states, xi, times)``,
``casadi_acceleration(state, xi, t)``, ``casadi_fields(state, t)``, and ``casadi_function`` gains a third
input ``t`` (after ``x`` and ``xi``, so positional calls of a time-independent library are unchanged).

Why the time, and not a rotation-angle input: the time is the one independent variable all known
kinematics share. A rotation-angle input would serve the body-fixed harmonics but not the Sun line (a second
input, with its own convention), and it would move the body's rotation model out of the library into every
caller (filter, NMPC, RSINDy), which would each have to agree on theta0, omega and the sign of the rotation.
With the time, the library owns theta(t) and s(t) from its context's constants, and every consumer passes
the one clock it already has (the filter's epoch, the NMPC's stage times, the sample times of a batch).

Time-independent libraries (the Earth one) ignore the time: their fields are called exactly as before, so
their numbers are bit-identical and existing callers need not change. A time-dependent library evaluated
without a time raises :class:`TimeRequiredError`, naming the terms and what they need the time for; there
is no default epoch.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from controllers.kernel.units import EARTH, CanonicalUnits, PlanetConstants, SmallBodyConstants

__all__ = [
    "TimeRequiredError",
    "SpacecraftProperties",
    "LibraryContext",
    "Term",
    "CandidateLibrary",
    "SindyModel",
    "default_terms",
    "default_library",
]

_INV_SQRT3 = 1.0 / math.sqrt(3.0)


class TimeRequiredError(ValueError):
    """A time-dependent library was evaluated without the time its terms need."""


@dataclass(frozen=True)
class SpacecraftProperties:
    """What the theoretical coefficients need to know about the spacecraft (SI units).

    Attributes:
        ballistic_coefficient: B = Cd * A / m [m^2/kg] (the drag-area-to-mass product, not m/(Cd A)).
        reference_density: atmospheric density at the library's reference radius [kg/m^3].
        srp_area_to_mass: Cr * A / m [m^2/kg], the cannonball SRP product (Cr the reflectivity coefficient).
    """

    ballistic_coefficient: float = 0.0
    reference_density: float = 0.0
    srp_area_to_mass: float = 0.0


@dataclass(frozen=True)
class LibraryContext:
    """Known constants the term fields use, in canonical units (rad/TU, DU)."""

    rotation_rate: float
    reference_altitude: float
    scale_height: float
    equatorial_radius: float
    flattening: float = 1.0 / 298.257223563  # WGS-84


# Field functions: (x, y, z, vx, vy, vz, ctx, xp[, t]) -> (fx, fy, fz). ``xp`` supplies sqrt, exp, sin, cos;
# ``t`` (canonical time since the library epoch) is passed only to terms that declare ``needs_time``.
FieldFunction = Callable[..., tuple]
# The body is a PlanetConstants (Earth library) or a SmallBodyConstants (rotating-body library); each
# library's theory functions read the attributes of their own kind.
BodyConstants = PlanetConstants | SmallBodyConstants
TheoryFunction = Callable[[Any, CanonicalUnits, SpacecraftProperties], float]


def _gravity(x, y, z, vx, vy, vz, ctx, xp):
    r2 = x * x + y * y + z * z
    inv_r3 = 1.0 / (r2 * xp.sqrt(r2))
    return x * inv_r3, y * inv_r3, z * inv_r3


def _j2(x, y, z, vx, vy, vz, ctx, xp):
    r2 = x * x + y * y + z * z
    inv_r5 = 1.0 / (r2 * r2 * xp.sqrt(r2))
    s = 5.0 * z * z / r2
    return -x * (1.0 - s) * inv_r5, -y * (1.0 - s) * inv_r5, -z * (3.0 - s) * inv_r5


def _drag(x, y, z, vx, vy, vz, ctx, xp):
    r2 = x * x + y * y + z * z
    r = xp.sqrt(r2)
    # Altitude over the oblate Earth to first order in the flattening: h = r - R (1 - f sin^2(lat)).
    # A spherical altitude would make the drag shape swing by +-20 % around an inclined VLEO orbit.
    altitude = r - ctx.equatorial_radius * (1.0 - ctx.flattening * z * z / r2)
    w = ctx.rotation_rate
    # Velocity relative to an atmosphere co-rotating about +z: v - w x r.
    ux = vx + w * y
    uy = vy - w * x
    uz = vz
    density_shape = xp.exp(-(altitude - ctx.reference_altitude) / ctx.scale_height)
    shape = density_shape * xp.sqrt(ux * ux + uy * uy + uz * uz)
    return shape * ux, shape * uy, shape * uz


def _j3(x, y, z, vx, vy, vz, ctx, xp):
    r2 = x * x + y * y + z * z
    inv_r7 = 1.0 / (r2 * r2 * r2 * xp.sqrt(r2))
    h = 3.0 * z - 7.0 * z * z * z / r2
    fz = 6.0 * z * z - 7.0 * z * z * z * z / r2 - 0.6 * r2
    return -x * h * inv_r7, -y * h * inv_r7, -fz * inv_r7


def _dummy(x, y, z, vx, vy, vz, ctx, xp):
    one = 0.0 * x + _INV_SQRT3  # keeps the sample shape for NumPy inputs
    return one, one, one


@dataclass(frozen=True)
class Term:
    """One candidate term: a vector field with one coefficient (or one per axis)."""

    name: str
    label: str
    field: FieldFunction
    theory: TheoryFunction
    gravitational: bool = False  # part of the conservative gravity field (moves a natural reference too)
    # None: a field of the state alone. Otherwise what the term needs the time for (named in the error
    # when a caller passes none), e.g. "the body's rotation angle theta0 + omega t"; the field then takes
    # the canonical time since the library epoch as its last argument.
    needs_time: str | None = None


def default_terms() -> tuple[Term, ...]:
    """The physics-informed terms of the thesis: gravity, J2, drag, J3 and a dummy."""
    return (
        Term("gravity", "r/|r|^3", _gravity, lambda b, u, s: -1.0, gravitational=True),
        Term(
            "j2",
            "f_J2",
            _j2,
            lambda b, u, s: 1.5 * b.j2 * (b.equatorial_radius / u.length_unit) ** 2,
            gravitational=True,
        ),
        Term(
            "drag",
            "f_drag",
            _drag,
            lambda b, u, s: -0.5 * s.reference_density * s.ballistic_coefficient * u.length_unit,
        ),
        Term(
            "j3",
            "f_J3",
            _j3,
            lambda b, u, s: 2.5 * b.j3 * (b.equatorial_radius / u.length_unit) ** 3,
            gravitational=True,
        ),
        Term("dummy", "f_dummy", _dummy, lambda b, u, s: 0.0),
    )


@dataclass(frozen=True)
class CandidateLibrary:
    """An ordered set of candidate terms with the canonical units and constants they are evaluated in.

    Use :func:`default_library` to build one from SI inputs.
    """

    terms: tuple[Term, ...]
    units: CanonicalUnits
    # The constants the fields read: a LibraryContext for the Earth library, a SmallBodyContext for the
    # rotating body (controllers.kernel.small_body_library); fields are duck-typed on it.
    context: Any
    per_axis: bool = False

    # --- shape ---------------------------------------------------------------------------------
    @property
    def n_terms(self) -> int:
        return len(self.terms)

    @property
    def n_coefficients(self) -> int:
        return self.n_terms * (3 if self.per_axis else 1)

    @property
    def term_names(self) -> tuple[str, ...]:
        return tuple(t.name for t in self.terms)

    @property
    def coefficient_names(self) -> tuple[str, ...]:
        if not self.per_axis:
            return self.term_names
        return tuple(f"{t.name}_{ax}" for t in self.terms for ax in "xyz")

    def index(self, name: str) -> int:
        try:
            return self.term_names.index(name)
        except ValueError:
            raise KeyError(f"no term named {name!r} in the library (terms: {', '.join(self.term_names)})") from None

    # --- time ----------------------------------------------------------------------------------
    @property
    def time_dependent(self) -> bool:
        """True when some term's field depends on time (see ``Term.needs_time``)."""
        return any(t.needs_time is not None for t in self.terms)

    def _require_time(self, time, caller: str) -> None:
        if time is None and self.time_dependent:
            needs = "; ".join(f"{t.name!r} needs {t.needs_time}" for t in self.terms if t.needs_time is not None)
            raise TimeRequiredError(
                f"{caller}: this library is time-dependent ({needs}), but no time was given; pass the time "
                "since the library epoch (canonical TU here; the SI entry points take times_si in seconds)"
            )

    def _field(self, term: Term, comps, xp, time):
        if term.needs_time is None:
            return term.field(*comps, self.context, xp)
        return term.field(*comps, self.context, xp, time)

    # --- evaluation ----------------------------------------------------------------------------
    def evaluate(self, states: np.ndarray, times: np.ndarray | float | None = None) -> np.ndarray:
        """Term fields at canonical states (N, 6) -> array (N, n_terms, 3).

        ``times``: canonical times since the library epoch, shape (N,) or a scalar for all samples; required
        when the library is time-dependent, ignored otherwise.
        """
        s = np.atleast_2d(np.asarray(states, dtype=float))
        if s.shape[-1] != 6:
            raise ValueError(f"states must have 6 columns [r, v] in canonical units, got shape {s.shape}")
        self._require_time(times, "CandidateLibrary.evaluate")
        t = None
        if times is not None and self.time_dependent:
            t = np.broadcast_to(np.asarray(times, dtype=float), (s.shape[0],)) if np.ndim(times) else float(times)
            if not np.all(np.isfinite(t)):
                raise ValueError("times must be finite")
        cols = (s[:, 0], s[:, 1], s[:, 2], s[:, 3], s[:, 4], s[:, 5])
        out = np.empty((s.shape[0], self.n_terms, 3))
        for k, term in enumerate(self.terms):
            fx, fy, fz = self._field(term, cols, np, t)
            out[:, k, 0] = fx
            out[:, k, 1] = fy
            out[:, k, 2] = fz
        return out

    def regression_matrix(self, states: np.ndarray, times: np.ndarray | float | None = None) -> np.ndarray:
        """The regression matrix Theta for stacked samples (``times`` as in :meth:`evaluate`).

        Shared coefficients: shape (3N, n_terms), rows ordered sample-major (x, y, z of sample 0, ...).
        Per-axis: shape (3N, 3 n_terms), block structure so that Theta @ vec(Xi) stacks the same way,
        with the coefficient of term k on axis i at column 3k + i.
        """
        f = self.evaluate(states, times)  # (N, K, 3)
        n, k, _ = f.shape
        if not self.per_axis:
            return f.transpose(0, 2, 1).reshape(3 * n, k)
        theta = np.zeros((n, 3, k, 3))
        for i in range(3):
            theta[:, i, :, i] = f[:, :, i]
        return theta.reshape(3 * n, 3 * k)

    @property
    def gravitational_mask(self) -> np.ndarray:
        """Boolean mask over coefficients: True where the term belongs to the gravity field."""
        per_term = np.array([t.gravitational for t in self.terms], dtype=bool)
        return np.repeat(per_term, 3) if self.per_axis else per_term

    def coefficient_matrix(self, coefficients: np.ndarray) -> np.ndarray:
        """A coefficient vector (n_coefficients,) as a (n_terms, 3) matrix."""
        c = np.asarray(coefficients, dtype=float).reshape(-1)
        if c.size != self.n_coefficients:
            raise ValueError(f"expected {self.n_coefficients} coefficients, got {c.size}")
        return c.reshape(self.n_terms, 3) if self.per_axis else np.repeat(c[:, None], 3, axis=1)

    def acceleration(
        self, states: np.ndarray, coefficients: np.ndarray, times: np.ndarray | float | None = None
    ) -> np.ndarray:
        """Model acceleration at canonical states (N, 6) -> (N, 3), canonical units (``times`` as in evaluate)."""
        return np.einsum("nkj,kj->nj", self.evaluate(states, times), self.coefficient_matrix(coefficients))

    def casadi_acceleration(self, state, coefficients, t=None):
        """Model acceleration as a CasADi expression of a 6-state, the coefficient vector and (if the library
        is time-dependent) the canonical time since the epoch ``t`` (a number or an SX/MX scalar)."""
        import casadi as ca

        self._require_time(t, "CandidateLibrary.casadi_acceleration")
        comps = [state[i] for i in range(6)]
        ax = ay = az = 0
        for k, term in enumerate(self.terms):
            fx, fy, fz = self._field(term, comps, ca, t)
            if self.per_axis:
                cx, cy, cz = coefficients[3 * k], coefficients[3 * k + 1], coefficients[3 * k + 2]
            else:
                cx = cy = cz = coefficients[k]
            ax, ay, az = ax + cx * fx, ay + cy * fy, az + cz * fz
        return ca.vertcat(ax, ay, az)

    def casadi_fields(self, state, t=None):
        """Term fields as a CasADi expression of a canonical 6-state (and the time ``t``, if the library is
        time-dependent) -> (3, n_terms), column k term k's field."""
        import casadi as ca

        self._require_time(t, "CandidateLibrary.casadi_fields")
        comps = [state[i] for i in range(6)]
        return ca.horzcat(*(ca.vertcat(*self._field(term, comps, ca, t)) for term in self.terms))

    def casadi_function(self, name: str = "model_acceleration"):
        """``ca.Function(name, [x(6), xi(n_coefficients)], [a(3)])`` in canonical units; a time-dependent
        library has a third input ``t`` (canonical time since the epoch): ``[x, xi, t]``."""
        import casadi as ca

        x = ca.SX.sym("x", 6)
        xi = ca.SX.sym("xi", self.n_coefficients)
        if not self.time_dependent:
            return ca.Function(name, [x, xi], [self.casadi_acceleration(x, xi)], ["x", "xi"], ["a"])
        t = ca.SX.sym("t")
        return ca.Function(name, [x, xi, t], [self.casadi_acceleration(x, xi, t)], ["x", "xi", "t"], ["a"])

    # --- theory ---------------------------------------------------------------------------------
    def theoretical_coefficients(
        self, body: BodyConstants = EARTH, spacecraft: SpacecraftProperties = SpacecraftProperties()
    ) -> np.ndarray:
        """Theoretical coefficient of each term (n_coefficients,), for the given body and spacecraft."""
        per_term = np.array([t.theory(body, self.units, spacecraft) for t in self.terms])
        return np.repeat(per_term, 3) if self.per_axis else per_term

    def with_per_axis(self, per_axis: bool = True) -> CandidateLibrary:
        return replace(self, per_axis=per_axis)


def default_library(
    reference_radius: float,
    scale_height: float,
    body: PlanetConstants = EARTH,
    length_unit: float | None = None,
    per_axis: bool = False,
    terms: Sequence[Term] | None = None,
) -> CandidateLibrary:
    """The thesis's library, built from SI inputs.

    Args:
        reference_radius: equatorial radius R plus the altitude at which the drag density shape is 1 [m]
            (e.g. R + 250 km).
        scale_height: the density scale height the drag shape assumes [m] (e.g. Vallado's band there).
        body: planet constants (mu, R, J2, J3, rotation rate).
        length_unit: canonical length unit [m]; default: the body's equatorial radius.
        per_axis: one coefficient per term and axis instead of one per term.
        terms: override the term list (default :func:`default_terms`).
    """
    if not reference_radius > body.equatorial_radius:
        raise ValueError(f"reference_radius must exceed the equatorial radius, got {reference_radius} m")
    if not scale_height > 0.0:
        raise ValueError(f"scale_height must be positive, got {scale_height} m")
    units = CanonicalUnits.for_body(body, length_unit)
    ctx = LibraryContext(
        rotation_rate=units.rate_to_canonical(body.rotation_rate),
        reference_altitude=(reference_radius - body.equatorial_radius) / units.length_unit,
        scale_height=scale_height / units.length_unit,
        equatorial_radius=body.equatorial_radius / units.length_unit,
    )
    return CandidateLibrary(tuple(terms) if terms is not None else default_terms(), units, ctx, per_axis)


@dataclass(frozen=True)
class SindyModel:
    """The shared currency: a library, a full-length coefficient vector, and which terms are active.

    Inactive terms have zero coefficients, so every model of one library has the same parameter vector
    layout (the NMPC's runtime parameters never change size when a model gains a term).
    """

    library: CandidateLibrary
    coefficients: np.ndarray
    # None (the default) means "the terms with a nonzero coefficient"; __post_init__ always stores an array.
    active: np.ndarray = field(default=None)  # type: ignore[arg-type]  # replaced in __post_init__
    theory: np.ndarray | None = None
    label: str = "model"

    def __post_init__(self) -> None:
        c = np.asarray(self.coefficients, dtype=float).reshape(-1).copy()
        if c.size != self.library.n_coefficients:
            raise ValueError(f"model needs {self.library.n_coefficients} coefficients, got {c.size}")
        if not np.all(np.isfinite(c)):
            raise ValueError("model coefficients must be finite")
        act = (
            np.abs(c.reshape(self.library.n_terms, -1)).max(axis=1) > 0.0
            if self.active is None
            else np.asarray(self.active, dtype=bool).reshape(-1).copy()
        )
        if act.size != self.library.n_terms:
            raise ValueError(f"active mask needs {self.library.n_terms} entries, got {act.size}")
        c.reshape(self.library.n_terms, -1)[~act] = 0.0
        c.setflags(write=False)
        act.setflags(write=False)
        object.__setattr__(self, "coefficients", c)
        object.__setattr__(self, "active", act)
        if self.theory is not None:
            th = np.asarray(self.theory, dtype=float).reshape(-1).copy()
            th.setflags(write=False)
            object.__setattr__(self, "theory", th)

    @classmethod
    def from_terms(cls, library: CandidateLibrary, values: dict[str, float], **kw) -> SindyModel:
        """A model from {term name: coefficient} (shared coefficients, or broadcast to all axes)."""
        c = np.zeros((library.n_terms, 3 if library.per_axis else 1))
        for name, value in values.items():
            c[library.index(name)] = value
        return cls(library, c.reshape(-1), **kw)

    def predict(self, states: np.ndarray, times: np.ndarray | float | None = None) -> np.ndarray:
        """Acceleration (N, 3) at canonical states (N, 6) and times (TU since the epoch), canonical units."""
        return self.library.acceleration(states, self.coefficients, times)

    def predict_si(self, states_si: np.ndarray, times_si: np.ndarray | float | None = None) -> np.ndarray:
        """Acceleration [m/s^2] (N, 3) at SI states [m, m/s] (N, 6) and times [s since the library epoch]."""
        u = self.library.units
        times = None if times_si is None else u.time_to_canonical(times_si)
        return u.acceleration_to_si(self.predict(u.state_to_canonical(states_si), times))

    def coefficient(self, name: str) -> float | np.ndarray:
        k = self.library.index(name)
        c = self.coefficients.reshape(self.library.n_terms, -1)[k]
        return float(c[0]) if c.size == 1 else c.copy()

    def with_coefficients(self, coefficients: np.ndarray, active: np.ndarray | None = None, label: str | None = None):
        return replace(
            self,
            coefficients=np.asarray(coefficients, dtype=float),
            active=self.active if active is None else active,
            label=self.label if label is None else label,
        )

    def equations(self, precision: int = 8) -> str:
        """Readable model, e.g. ``a = -1.00000 r/|r|^3 + 1.6239e-3 f_J2 (theory 1.6240e-3)``."""
        lib = self.library
        cm = self.coefficients.reshape(lib.n_terms, -1)
        th = None if self.theory is None else self.theory.reshape(lib.n_terms, -1)
        lines = []
        axes = ("",) if not lib.per_axis else ("_x", "_y", "_z")
        for j, ax in enumerate(axes):
            parts = []
            for k, term in enumerate(lib.terms):
                if not self.active[k]:
                    continue
                s = f"{cm[k, j]:+.{precision}g} {term.label}"
                if th is not None and np.isfinite(th[k, j]):
                    s += f" (theory {th[k, j]:.{precision}g})"
                parts.append(s)
            rhs = " ".join(parts) if parts else "0"
            lines.append(f"a{ax} = {rhs.lstrip('+')}")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.equations()
