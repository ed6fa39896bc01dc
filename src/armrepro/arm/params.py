"""Parameters of the planar 2-joint, 6-muscle arm (SI units, radians).

Every number is tagged as in ``docs/model.md`` (which gives each one's source and confidence):

* [paper]   stated by Crowder, Abreu & Kirsch (IEEE TNSRE 2021);
* [derived] computed from a source the paper names (Winter's anthropometric ratios);
* [chosen]  not given by the papers; picked from cited sources or public relatives.

Derived values (segment lengths, masses, inertias, V_max, scaled forces) are properties computed
from their formulas, never typed-in rounded numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

#: Muscle order used for every action, activation and parameter vector.
MUSCLE_NAMES: tuple[str, ...] = (
    "anterior_deltoid",
    "posterior_deltoid",
    "brachialis",
    "triceps_short_head",
    "biceps",
    "triceps_long_head",
)
MUSCLE_CODES: tuple[str, ...] = ("AD", "PD", "BRA", "TRIsh", "BIC", "TRIl")
N_MUSCLES = len(MUSCLE_NAMES)
#: State layout: x = [q1, q2, dq1, dq2, a1..a6].
STATE_SIZE = 4 + N_MUSCLES
#: Muscle strength of a run unless told otherwise: the factor of every maximum isometric force [-]
#: (the paper's 100 % condition). ``ArmParams``, ``ArmReachEnv`` and the config schema default to it.
DEFAULT_STRENGTH = 1.0

# Winter, Biomechanics and Motor Control of Human Movement, Table 4.1 / Fig. 4.1 [derived].
WINTER_UPPER_ARM_LENGTH = 0.186  # x height
WINTER_FOREARM_LENGTH = 0.146  # x height (elbow -> ulnar styloid)
WINTER_HAND_LENGTH = 0.108  # x height (wrist -> fingertip)
WINTER_UPPER_ARM_MASS = 0.028  # x body mass
WINTER_FOREARM_HAND_MASS = 0.022  # x body mass (forearm + hand)
WINTER_UPPER_ARM_COM = 0.436  # x upper-arm length, from the shoulder
WINTER_FOREARM_HAND_COM = 0.682  # x forearm length, from the elbow
WINTER_UPPER_ARM_GYRATION = 0.322  # x upper-arm length, about the COM
WINTER_FOREARM_HAND_GYRATION = 0.468  # x forearm length, about the COM

# Garner & Pandy (2003) muscle-group values via a third-party transcription [chosen within source].
GP_DELTOID_FMAX = 2044.65  # N, whole deltoid
GP_TRICEPS_FMAX = 2332.92  # N, whole triceps
GP_BICEPS_FMAX = 849.29  # N
GP_BRACHIALIS_FMAX = 583.76  # N
GP_DELTOID_LOPT = 0.1280  # m
GP_TRICEPS_LOPT = 0.0877  # m
GP_BICEPS_LOPT = 0.1422  # m
GP_BRACHIALIS_LOPT = 0.1028  # m

_DEG = math.pi / 180.0


def _default_f_max() -> tuple[float, ...]:
    # Splits [chosen]: AD = PD = deltoid/3 (middle third dropped); TRIsh = 2/3, TRIl = 1/3 of triceps.
    return (
        GP_DELTOID_FMAX / 3.0,
        GP_DELTOID_FMAX / 3.0,
        GP_BRACHIALIS_FMAX,
        2.0 * GP_TRICEPS_FMAX / 3.0,
        GP_BICEPS_FMAX,
        GP_TRICEPS_FMAX / 3.0,
    )


def _default_l_opt() -> tuple[float, ...]:
    # The group optimal fibre length is used for every part of a group [chosen].
    return (
        GP_DELTOID_LOPT,
        GP_DELTOID_LOPT,
        GP_BRACHIALIS_LOPT,
        GP_TRICEPS_LOPT,
        GP_BICEPS_LOPT,
        GP_TRICEPS_LOPT,
    )


def _default_moment_arms() -> tuple[tuple[float, float], ...]:
    # Constant moment arms (shoulder, elbow) in m, Kambara et al. 2009 as coded in `pyarm` [chosen].
    return (
        (0.040, 0.0),
        (-0.040, 0.0),
        (0.0, 0.025),
        (0.0, -0.025),
        (0.028, 0.028),
        (-0.035, -0.035),
    )


#: The joint-stop models of ``ArmParams.joint_stops``; the kernel receives the index as ``stop_model``.
JOINT_STOPS: tuple[str, ...] = ("rigid", "clamp", "soft")
#: kernel scalars of ``ArmParams.limit_solimp``, in its order
SOLIMP_SCALARS: tuple[str, ...] = ("limit_dmin", "limit_dmax", "limit_width", "limit_mid", "limit_power")


def check_solimp(solimp: tuple[float, ...]) -> None:
    """Raise ValueError unless ``solimp`` = (0 < d_min <= d_max < 1, width > 0 [rad], 0 < midpoint < 1, power >= 1)."""
    if len(solimp) != 5 or not all(math.isfinite(v) for v in solimp):
        raise ValueError(f"limit_solimp must be 5 finite numbers (d_min, d_max, width, midpoint, power), got {solimp!r}")
    dmin, dmax, width, mid, power = solimp
    if not (0.0 < dmin <= dmax < 1.0 and width > 0.0 and 0.0 < mid < 1.0 and power >= 1.0):
        raise ValueError(f"limit_solimp needs 0 < d_min <= d_max < 1, width > 0, 0 < midpoint < 1, power >= 1; "
                         f"got {solimp!r}")


@dataclass(frozen=True)
class ArmParams:
    """All constants of the arm model; SI units (m, kg, s, N, rad).

    ``strength`` scales every maximum isometric force, passive force included (0.5 = the paper's
    50 % condition).
    """

    strength: float = DEFAULT_STRENGTH  # [paper] 1.0 or 0.5
    body_mass: float = 80.0  # kg [paper]
    height: float = 1.77  # m [paper]
    endpoint_from_elbow: float = 0.330  # m, L2e, elbow -> mid-hand [chosen: gives 27 +- 17 cm]
    f_max: tuple[float, ...] = field(default_factory=_default_f_max)  # N at strength 1
    l_opt: tuple[float, ...] = field(default_factory=_default_l_opt)  # m
    moment_arms: tuple[tuple[float, float], ...] = field(default_factory=_default_moment_arms)
    q_opt: tuple[float, float] = (55.0 * _DEG, 55.0 * _DEG)  # rad, optimal-length posture [chosen]
    t_act: float = 0.010  # s, activation time constant [chosen: OpenSim VandenBogert2011Muscle]
    t_deact: float = 0.040  # s, deactivation time constant [chosen: same source]
    fl_width: float = 0.63  # Gaussian force-length width W [chosen: same source]
    fv_a_hill: float = 0.25  # Hill curvature A [chosen: same source]
    fv_g_max: float = 1.4  # eccentric force plateau [chosen: same source]
    vmax_per_lopt: float = 10.0  # V_max = 10 L_opt per second [chosen: same source]
    pee_slack: float = 1.5  # normalised PEE slack length [chosen, see docs/model.md]
    pee_stiffness: float = 16.0  # k_PE, reaches the cap at 1.75 L_opt [chosen]
    pee_cap: float = 1.0  # passive force cap in units of F_max [chosen]
    q_min: tuple[float, float] = (0.0, 0.0)  # rad, joint stops [chosen: MotorNet TwoDofArm]
    q_max: tuple[float, float] = (140.0 * _DEG, 160.0 * _DEG)  # rad [chosen: MotorNet TwoDofArm]
    dt: float = 0.020  # s, control period [paper]
    joint_damping: float = 0.0  # N m s/rad, viscous damping per joint [paper: none; reading joint-damping: 1.0]
    # joint stops (docs/model.md, "Joint limits"): "rigid" = a rigid unilateral constraint with inelastic impact
    # [chosen: Newton's equations with a contact constraint]; "clamp" = MotorNet's inelastic clamp, which leaves
    # the other joint the free arm's acceleration (reading clamp-stops); "soft" = MuJoCo's soft limits
    # (reading soft-joint-limits, as in MuJoCo's own 2-link 6-muscle arm26)
    joint_stops: str = "rigid"
    limit_timeconst: float = 0.02  # s, solref time constant of the soft limits (MuJoCo default; "soft" only)
    limit_dampratio: float = 1.0  # solref damping ratio of the soft limits (MuJoCo default: 1, critical)
    #: solimp of the soft limits: (d_min, d_max, width [rad], midpoint, power), MuJoCo's defaults
    limit_solimp: tuple[float, ...] = (0.9, 0.95, 0.001, 0.5, 2.0)

    def __post_init__(self) -> None:
        # Normalise sequences to tuples of floats so the dataclass stays hashable and frozen.
        object.__setattr__(self, "f_max", tuple(float(v) for v in self.f_max))
        object.__setattr__(self, "l_opt", tuple(float(v) for v in self.l_opt))
        object.__setattr__(
            self, "moment_arms", tuple((float(r[0]), float(r[1])) for r in self.moment_arms)
        )
        object.__setattr__(self, "q_opt", tuple(float(v) for v in self.q_opt))
        object.__setattr__(self, "q_min", tuple(float(v) for v in self.q_min))
        object.__setattr__(self, "q_max", tuple(float(v) for v in self.q_max))
        object.__setattr__(self, "limit_solimp", tuple(float(v) for v in self.limit_solimp))
        if not (self.strength > 0.0 and math.isfinite(self.strength)):
            raise ValueError(f"strength must be a positive finite number, got {self.strength!r}")
        for name in ("body_mass", "height", "endpoint_from_elbow", "t_act", "t_deact", "fl_width",
                     "fv_a_hill", "vmax_per_lopt", "pee_stiffness", "dt"):
            value = getattr(self, name)
            if not (value > 0.0 and math.isfinite(value)):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        if not (self.joint_damping >= 0.0 and math.isfinite(self.joint_damping)):
            raise ValueError(f"joint_damping must be a non-negative finite number [N m s/rad], got {self.joint_damping!r}")
        if self.joint_stops not in JOINT_STOPS:
            raise ValueError(f"joint_stops must be one of {', '.join(JOINT_STOPS)}, got {self.joint_stops!r}")
        if not (self.limit_timeconst > 0.0 and math.isfinite(self.limit_timeconst)):
            raise ValueError(f"limit_timeconst must be a positive finite number [s], got {self.limit_timeconst!r}")
        if not (self.limit_dampratio > 0.0 and math.isfinite(self.limit_dampratio)):
            raise ValueError(f"limit_dampratio must be a positive finite number, got {self.limit_dampratio!r}")
        check_solimp(self.limit_solimp)
        if self.fv_g_max <= 1.0:
            raise ValueError(f"fv_g_max must exceed 1 (eccentric force > isometric), got {self.fv_g_max}")
        for name in ("f_max", "l_opt", "moment_arms"):
            if len(getattr(self, name)) != N_MUSCLES:
                raise ValueError(
                    f"{name} needs one entry per muscle ({N_MUSCLES}: {', '.join(MUSCLE_CODES)}), "
                    f"got {len(getattr(self, name))}"
                )
        if any(v <= 0.0 for v in self.f_max) or any(v <= 0.0 for v in self.l_opt):
            raise ValueError("f_max and l_opt must be positive for every muscle")
        for j in range(2):
            if not self.q_min[j] < self.q_max[j]:
                raise ValueError(f"joint {j + 1}: q_min {self.q_min[j]} must be below q_max {self.q_max[j]}")

    # --- segments [derived] ---------------------------------------------------------------
    @property
    def upper_arm_length(self) -> float:
        """L1, shoulder to elbow [m]."""
        return WINTER_UPPER_ARM_LENGTH * self.height

    @property
    def forearm_length(self) -> float:
        """Lf, elbow to wrist [m]."""
        return WINTER_FOREARM_LENGTH * self.height

    @property
    def hand_length(self) -> float:
        """Lh, wrist to fingertip [m]."""
        return WINTER_HAND_LENGTH * self.height

    @property
    def upper_arm_mass(self) -> float:
        """m1 [kg]."""
        return WINTER_UPPER_ARM_MASS * self.body_mass

    @property
    def forearm_mass(self) -> float:
        """m2, forearm + hand [kg]."""
        return WINTER_FOREARM_HAND_MASS * self.body_mass

    @property
    def upper_arm_com(self) -> float:
        """r1, COM distance from the shoulder [m]."""
        return WINTER_UPPER_ARM_COM * self.upper_arm_length

    @property
    def forearm_com(self) -> float:
        """r2, forearm+hand COM distance from the elbow [m]."""
        return WINTER_FOREARM_HAND_COM * self.forearm_length

    @property
    def upper_arm_inertia(self) -> float:
        """I1 about the COM [kg m^2]."""
        return self.upper_arm_mass * (WINTER_UPPER_ARM_GYRATION * self.upper_arm_length) ** 2

    @property
    def forearm_inertia(self) -> float:
        """I2 about the COM [kg m^2]."""
        return self.forearm_mass * (WINTER_FOREARM_HAND_GYRATION * self.forearm_length) ** 2

    # --- mass-matrix coefficients: M11 = a + 2b cos q2, M12 = d + b cos q2, M22 = d --------
    @property
    def mass_coeffs(self) -> tuple[float, float, float]:
        """(a, b, d) with M11 = a + 2 b cos q2, M12 = d + b cos q2, M22 = d [kg m^2]."""
        m1, m2 = self.upper_arm_mass, self.forearm_mass
        l1, r1, r2 = self.upper_arm_length, self.upper_arm_com, self.forearm_com
        d = self.forearm_inertia + m2 * r2**2
        a = self.upper_arm_inertia + m1 * r1**2 + d + m2 * l1**2
        b = m2 * l1 * r2
        return a, b, d

    # --- muscles --------------------------------------------------------------------------
    @cached_property
    def moment_arm_matrix(self) -> np.ndarray:
        """R, shape (6, 2): rows muscles, columns (shoulder, elbow) [m]."""
        r = np.array(self.moment_arms, dtype=np.float64)
        r.setflags(write=False)
        return r

    @cached_property
    def f_max_scaled(self) -> np.ndarray:
        """strength x F_max per muscle, shape (6,) [N]."""
        f = self.strength * np.array(self.f_max, dtype=np.float64)
        f.setflags(write=False)
        return f

    @cached_property
    def l_opt_array(self) -> np.ndarray:
        """Optimal fibre lengths, shape (6,) [m]."""
        v = np.array(self.l_opt, dtype=np.float64)
        v.setflags(write=False)
        return v

    @cached_property
    def v_max(self) -> np.ndarray:
        """Maximum shortening velocity V_max = vmax_per_lopt x L_opt, shape (6,) [m/s]."""
        v = self.vmax_per_lopt * self.l_opt_array
        v.setflags(write=False)
        return v

    def kernel_scalars(self) -> dict[str, float]:
        """The scalar parameters of the compiled kernel by name (SI units, radians)."""
        a, b, d = self.mass_coeffs
        return {
            "mass_a": a, "mass_b": b, "mass_d": d, "t_act": self.t_act, "t_deact": self.t_deact,
            "fl_width": self.fl_width, "fv_a_hill": self.fv_a_hill, "fv_g_max": self.fv_g_max,
            "pee_slack": self.pee_slack, "pee_stiffness": self.pee_stiffness, "pee_cap": self.pee_cap,
            "q_opt1": self.q_opt[0], "q_opt2": self.q_opt[1], "q_min1": self.q_min[0],
            "q_min2": self.q_min[1], "q_max1": self.q_max[0], "q_max2": self.q_max[1],
            "joint_damping": self.joint_damping, "stop_model": float(JOINT_STOPS.index(self.joint_stops)),
            "limit_timeconst": self.limit_timeconst,
            "limit_dampratio": self.limit_dampratio, **dict(zip(SOLIMP_SCALARS, self.limit_solimp)),
        }

    def kernel_muscle_columns(self) -> dict[str, np.ndarray]:
        """The per-muscle columns of the compiled kernel by name, each shape (6,) (N, m, m/s, m, m)."""
        r = self.moment_arm_matrix
        return {"f_max": self.f_max_scaled, "l_opt": self.l_opt_array, "v_max": self.v_max,
                "r_shoulder": r[:, 0], "r_elbow": r[:, 1]}

    @cached_property
    def packed(self) -> tuple[np.ndarray, np.ndarray]:
        """Flat arrays for the compiled kernel: (muscle table (6, 5), scalars (26,)), laid out by name."""
        from armrepro.arm.kernel import MUSCLE_COLUMNS, SCALARS  # the layout lives with the kernel

        cols, scalars = self.kernel_muscle_columns(), self.kernel_scalars()
        if set(cols) != set(MUSCLE_COLUMNS) or set(scalars) != set(SCALARS):
            raise AssertionError("ArmParams kernel values and the kernel layout name different parameters")
        mus = np.empty((N_MUSCLES, len(MUSCLE_COLUMNS)), dtype=np.float64)
        for j, name in enumerate(MUSCLE_COLUMNS):
            mus[:, j] = cols[name]
        sc = np.array([scalars[name] for name in SCALARS], dtype=np.float64)
        mus.setflags(write=False)
        sc.setflags(write=False)
        return mus, sc
