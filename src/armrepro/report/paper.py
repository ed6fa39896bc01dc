"""Every number the paper reports, each with the table, figure or section it comes from.

Crowder, Abreu & Kirsch, "Hindsight Experience Replay Improves Reinforcement Learning for Control
of a MIMO Musculoskeletal Model of the Human Arm", IEEE TNSRE 29:1016-1025 (2021),
doi:10.1109/TNSRE.2021.3081056 (author manuscript, PMC).

This is the only module of the project that holds the paper's numbers. Values printed in a table
are exact (``approximate=False``); values stated loosely in the text ("about", "approximately",
"almost") or only visible in a figure are marked ``approximate=True`` and are rendered with "≈".
The paper's figures are not digitised here: every figure value below is the one its text states.
Units: fractions in [0, 1], seconds, simulated minutes, MB.
"""

from __future__ import annotations

from dataclasses import dataclass

CITATION = ("Crowder, Abreu & Kirsch, IEEE Trans. Neural Syst. Rehabil. Eng. 29:1016-1025 (2021), "
            "doi:10.1109/TNSRE.2021.3081056")

@dataclass(frozen=True)
class PaperValue:
    """One published value: number (or text), where it is stated, and whether it is approximate."""

    value: float | int | str | None
    source: str
    approximate: bool = False
    unit: str = ""
    quote: str = ""

    @property
    def number(self) -> float:
        """The value as a float (for numeric values only)."""
        if isinstance(self.value, bool) or not isinstance(self.value, (int, float)):
            raise TypeError(f"paper value from {self.source} is not a number: {self.value!r}")
        return float(self.value)

    def text(self, fmt: str = "{:g}") -> str:
        """The value as printed in the report, e.g. '≈ 0.3 s' or '0.94'."""
        if self.value is None:
            core = "not stated"
        elif isinstance(self.value, str):
            core = self.value
        else:
            core = fmt.format(self.value) + (f" {self.unit}" if self.unit else "")
        return ("≈ " if self.approximate and not isinstance(self.value, str) else "") + core

    def label(self, fmt: str = "{:g}") -> str:
        """'paper: <value> (<source>[, approx., from text])' for figure annotations and captions."""
        how = ", approx., from text" if self.approximate else ""
        return f"paper: {self.text(fmt)} ({self.source}{how})"


# --- protocol (§II) ---------------------------------------------------------------------------
SEEDS_PER_CONDITION = PaperValue(32, "§II.D, §III.A")  # controllers trained per condition
TOTAL_TIMESTEPS = PaperValue(100_000, "§II.D")  # 20 ms steps per training run
DT = PaperValue(0.02, "§II.A, §II.D", unit="s")
EVAL_EVERY_MINUTES = PaperValue(5, "§II.D", unit="min")  # and at the end of training
EVAL_REACHES = PaperValue(100, "§II.D")
TARGET_RADIUS_M = PaperValue(0.075, "§II.B", unit="m")
TARGET_RADII_CM: tuple[float, ...] = (7.5, 5.0, 2.5, 1.25, 0.625)  # §II.E, Figs 6-7
TIMEOUT_S = PaperValue(1.0, "§II.D.1", unit="s")
DWELL_S = PaperValue(0.1, "§II.D.1", unit="s")
MAX_TIME_TO_TARGET_S = PaperValue(0.9, "§II.D.2", unit="s")
TARGET_SEPARATION_M = PaperValue(0.27, "§II.B", unit="m", quote="27 ± 17 cm (mean ± SD)")
ACTIVE_THRESHOLD = PaperValue(0.10, "§II.D")  # a muscle is "active" above 10 % activation
COACT_MIN_SUCCESS = PaperValue(0.90, "§II.D")  # distributions use controllers with > 90 % success
EXTREME_LOW = PaperValue(0.05, "§III.D")
EXTREME_HIGH = PaperValue(0.95, "§III.D")

# --- Table I: fraction of controllers successfully trained ----------------------------------
#: (condition, strength) -> fraction of the 32 controllers that acquired >= 1 target in the final
#: 100-reach evaluation.
TABLE_I: dict[tuple[str, float], float] = {  # Table I
    ("DDPG", 0.5): 0.22, ("DDPG-HER", 0.5): 0.94, ("TD3", 0.5): 0.78, ("TD3-HER", 0.5): 0.94,
    ("DDPG", 1.0): 0.34, ("DDPG-HER", 1.0): 1.00, ("TD3", 1.0): 0.75, ("TD3-HER", 1.0): 0.94,
}
TABLE_I_SOURCE = "Table I"


def studied(condition: str) -> bool:
    """Whether the paper trained ``condition`` (a column of its Table I); its values do not apply otherwise."""
    return any(c == condition for c, _ in TABLE_I)


def table_i_fraction(condition: str, strength: float) -> float | None:
    """Table I's fraction trained of one cell; None for a cell the paper does not have."""
    return TABLE_I.get((condition, strength))


def table_i_count(condition: str, strength: float) -> int | None:
    """Controllers trained out of 32 implied by Table I (fraction x 32, rounded; §III.A agrees); None if not in it."""
    f = table_i_fraction(condition, strength)
    return None if f is None else round(f * SEEDS_PER_CONDITION.number)


TRAINED_HER = PaperValue(0.95, "§III.A, §IV.A", quote="95% of controllers trained using HER")  # 122/128
TRAINED_NO_HER = PaperValue(0.52, "§III.A", quote="only 52% ... without HER")  # 67/128
TRAINED_TD3_HER_COUNT = PaperValue("60/64", "§III.A")
TRAINED_DDPG_HER_COUNT = PaperValue("62/64", "§III.A")

# --- Figs 3 and 4: learning curves (values stated in the text) -------------------------------
FINAL_SUCCESS_HER = PaperValue(1.0, "§III.B-C, Figs 3A/4A", approximate=True,
                               quote="almost 100% of the time")
FINAL_SUCCESS_NO_HER = PaperValue(0.10, "§III.B-C, Figs 3A/4A", approximate=True,
                                  quote="only about 10% of the time")
FINAL_TIME_TO_TARGET_S = PaperValue(0.3, "§III.B-C, §IV.B-C, Figs 3B/4B", approximate=True, unit="s",
                                    quote="around 0.3 seconds at the end of training")
#: (condition, strength) -> simulated minutes of training until HER performance plateaued.
PLATEAU_MINUTES: dict[tuple[str, float], PaperValue] = {
    ("DDPG-HER", 1.0): PaperValue(20, "§III.B, Fig 3A", approximate=True, unit="min"),
    ("TD3-HER", 1.0): PaperValue(20, "§III.B, Fig 3A", approximate=True, unit="min"),
    ("DDPG-HER", 0.5): PaperValue(30, "§III.C, Fig 4A", approximate=True, unit="min"),
    ("TD3-HER", 0.5): PaperValue(25, "§III.C, Fig 4A", approximate=True, unit="min"),
}
NO_HER_PLATEAU = PaperValue("not reached in 33 min", "§III.B-C",
                            quote="did not complete training by the end of the 33 minute training period")
INITIAL_TIME_TO_TARGET_S = PaperValue(
    0.0, "§III.B-C, Figs 3B/4B", approximate=True, unit="s",
    quote="Time to target typically increased from around 0 seconds at the beginning of training (because the "
          "controller only acquired targets that spawned on top of the endpoint of the arm) to around 0.3 "
          "seconds at the end of training")
DDPG_NO_TARGETS_EARLY = PaperValue(
    "DDPG without HER: no target acquired at the beginning of training", "§III.B-C, Figs 3B/4B",
    quote="controllers trained using DDPG without HER were unable to acquire any targets at the beginning of "
          "training")
DDPG_TTT_HIGHEST = PaperValue(
    "DDPG without HER: time to target higher than every other condition", "§III.B, Fig 3B",
    quote="times to target were higher than for all other conditions (Figure 3b, green curve)")  # 100 % only
WEAKER_PLATEAUS_LATER = PaperValue(
    "HER plateau later at 50 % (25-30 min) than at 100 % (20 min)", "§III.C, Figs 3A/4A",
    quote="In the 100% muscle force condition, performance plateaued in 20 minutes, whereas for the 50% muscle "
          "force condition, performance plateaued in 25–30 minutes for controllers trained using HER. This "
          "suggests that decreasing muscle forces increased training time for controllers trained using HER.")
FIG3_CAPTION = PaperValue(
    "HER controllers performed better; DDPG without HER acquired no targets at early time points",
    "Fig 3 caption")
FIG4_CAPTION = PaperValue(
    "HER controllers performed better; DDPG without HER acquired no targets at early time points",
    "Fig 4 caption")
#: the condition the paper says acquires no target early (§III.B-C) and has the highest time to target (§III.B)
NO_TARGETS_EARLY_CONDITION = "DDPG"
HIGHEST_TTT_CONDITION = "DDPG"
HIGHEST_TTT_STRENGTH = 1.0  # the paper says it for Fig 3B (100 % force) only


def final_success(condition: str, her: bool) -> PaperValue | None:
    """The paper's final success for ``condition`` (≈ 1.0 with HER, ≈ 0.10 without); None if it did not train it."""
    if not studied(condition):
        return None
    return FINAL_SUCCESS_HER if her else FINAL_SUCCESS_NO_HER


def final_time_to_target(condition: str) -> PaperValue | None:
    """The paper's final time to target (≈ 0.3 s) for ``condition``; None if it did not train it."""
    return FINAL_TIME_TO_TARGET_S if studied(condition) else None


def plateau(condition: str, strength: float, her: bool) -> PaperValue | None:
    """The paper's plateau of ``condition`` at ``strength``: minutes with HER, "not reached" without; None if absent."""
    if not studied(condition):
        return None
    return PLATEAU_MINUTES.get((condition, strength)) if her else NO_HER_PLATEAU

# --- Fig 5: example reaches -------------------------------------------------------------------
FIG5_EXAMPLES: dict[str, PaperValue] = {
    "good": PaperValue("TD3, 100 % force: accelerates to the target, decelerates near its centre",
                       "Fig 5A"),
    "borderline": PaperValue("DDPG-HER, 50 % force: moves away first, enters the target near its edge",
                             "Fig 5B"),
    "poor": PaperValue("TD3, 100 % force: remains mostly motionless near the joint angle limit", "Fig 5C"),
}

# --- the paper's figure of each strength (fraction of F_max) -------------------------------------
LEARNING_CURVE_FIGURES: dict[float, int] = {1.0: 3, 0.5: 4}  # Figs 3-4
SMALLER_TARGET_FIGURES: dict[float, int] = {1.0: 6, 0.5: 7}  # Figs 6-7
ACTIVATION_FIGURES: dict[float, int] = {1.0: 1, 0.5: 2}  # Supplementary Figs 1-2

# --- Figs 6 and 7: smaller targets ------------------------------------------------------------
SHRINK_CAPTION = PaperValue(
    "targets above 5.0 cm acquired with little decrease in performance; below 2.5 cm difficult; HER "
    "better than no HER for all but the smallest targets", "Figs 6-7 captions")
HER_ACQUIRE_5CM = PaperValue(1.0, "§III.E-F",
                             quote="All controllers that used HER were able to acquire 5.0 cm targets")
DIFFICULT_BELOW_CM = PaperValue(2.5, "Figs 6-7 captions", unit="cm",
                                quote="Targets below 2.5 cm in radius were difficult for the controllers to "
                                      "acquire")
LITTLE_DECREASE_5CM = PaperValue("little decrease from 7.5 to 5.0 cm", "Figs 6-7 captions",
                                 quote="Targets above 5.0 cm in radius were acquired with little decrease")
HER_BETTER_EXCEPT_SMALLEST = PaperValue("HER > no HER for all but the smallest targets", "Figs 6-7 captions")

# --- Supplementary Figs 1-3: activations and coactivation ------------------------------------
EXTREME_FRACTION = PaperValue(0.80, "§III.D, Suppl. Figs 1-2",
                              quote="80% of the commanded muscle activation levels were either below 5% "
                                    "or above 95%")
COACTIVATION_MODE = PaperValue(3, "§III.D, Suppl. Fig 3", quote="a single mode at 3 muscles activated")
COACTIVATION_EXACTLY_3 = PaperValue(0.50, "§III.D, Suppl. Fig 3",
                                    quote="During 50% of time points, exactly 3 muscles were coactivated")
COACTIVATION_MORE_THAN_3 = PaperValue(0.38, "§III.D, Suppl. Fig 3",
                                      quote="during another 38% ... more than 3 muscles")

ACTIVATIONS_SIMILAR = PaperValue(
    "similar activation distributions across HER algorithms and forces", "§III.D, Suppl. Figs 1-2",
    quote="For both conditions and both controller configurations (DDPG-HER and TD3-HER), the controllers "
          "adopted similar strategies.")
COACTIVATION_SIMILAR = PaperValue(
    "similar coactivation distributions across HER algorithms and forces", "§III.D, Suppl. Fig 3",
    quote="The distributions of coactivated muscles for all conditions and all controllers were similar.")
COACTIVATION_LEFT_SKEWED = PaperValue(
    "left-skewed distribution of coactive muscles", "§III.D, Suppl. Fig 3",
    quote="The distributions were left-skewed and had a single mode at 3 muscles activated.")

# --- Training cost (§IV.D), TD3-HER on a quad-core Intel Core i7-4810MQ at 2.8 GHz ------------
COST_CONDITION = "TD3-HER"  # the condition the paper timed (§IV.D)
FAILED_BEHAVIOUR = PaperValue(
    "nearly motionless near the limits of motion, outputs close to 0", "§IV.A, Fig 5C",
    quote="controllers that failed to acquire any targets at the end of training tended to remain nearly "
          "motionless near the limits of motion (Figure 5c). These controllers typically output relative "
          "muscle stimulation values that were close to 0.")
BORDERLINE_BEHAVIOUR = PaperValue(
    "moved indirectly towards the target, acquired some targets", "§IV.A, Fig 5B",
    quote="Controllers that were able to acquire some targets frequently moved indirectly towards the target "
          "and acquired the target near the edge of the target region")
TRAIN_WALL_MINUTES = PaperValue(6, "§IV.D", approximate=True, unit="min",
                                quote="The entire training process ... took only 6 minutes")
TRAIN_MEMORY_MB = PaperValue(500, "§IV.D", approximate=True, unit="MB", quote="about 500 MB of RAM")
#: 20 % of a 4-core machine, expressed as cores busy
TRAIN_CPU_CORES = PaperValue(0.2 * 4, "§IV.D", approximate=True, unit="cores",
                             quote="20% of the computational power of a machine with a quad-core ... CPU")

# --- §IV.A: retraining and extra training ----------------------------------------------------
RETRAIN_MINUTES = PaperValue(
    "20-25 min", "§IV.A", approximate=True,
    quote="a new controller could be trained quickly. [...] this is not a major concern since training a new "
          "controller takes only 20–25 minutes.")
#: the span of RETRAIN_MINUTES [simulated minutes]; §IV.D puts a whole 33-minute training at 6 wall
#: minutes, so "20-25 minutes" reads as simulated time to the plateau (§III.B-C: 20, 25-30 min)
RETRAIN_MINUTES_RANGE: tuple[float, float] = (20.0, 25.0)
EXTRA_TRAINING_BORDERLINE = PaperValue(
    1.0, "§IV.A", approximate=True,
    quote="In a few cases, we provided these controllers with additional training time, and the controllers "
          "were able to learn to acquire nearly 100% of targets")
EXTRA_TRAINING_FAILED = PaperValue(
    "no improvement", "§IV.A",
    quote="Providing additional training time to controllers that did not produce movement did not improve "
          "results")
