"""Experiment plans: the schema, the YAML loader, the subjects' condition orders, safe names.

The bottom layer: a plan is plain validated data (pydantic) that every other part reads.

Main entry points
-----------------
load_plan, parse_plan
    A plan from a YAML file or text, with one clear error per bad field.
resolve_plan_path, shipped_plans
    A plan argument (a file, or the name of a plan shipped with hoexp) as a path.
Plan
    The schema (conditions, timing, forcing, design, training, platform, simulated pilot, analysis, quality).
"""

from hoexp.plan.design import carryover_counts, is_latin_square, latin_square_problems, williams_design
from hoexp.plan.loader import (
    PLANS_DIR,
    format_validation_error,
    load_plan,
    parse_plan,
    plan_sha256,
    resolve_plan_path,
    shipped_plans,
)
from hoexp.plan.names import SAFE_NAME, check_name
from hoexp.plan.quality import QualityLimits
from hoexp.plan.schema import (
    Actuator,
    Analysis,
    AnalysisGrid,
    Condition,
    ControlledElement,
    Design,
    DisplaySettings,
    Forcing,
    Motion,
    PilotParameters,
    Plan,
    Platform,
    Range,
    Remnant,
    SessionBreaks,
    SimulatedPilot,
    Sinusoid,
    Stick,
    Timing,
    Training,
)

__all__ = [
    "PLANS_DIR",
    "SAFE_NAME",
    "Actuator",
    "Analysis",
    "AnalysisGrid",
    "Condition",
    "ControlledElement",
    "Design",
    "DisplaySettings",
    "Forcing",
    "Motion",
    "PilotParameters",
    "QualityLimits",
    "Plan",
    "Platform",
    "Range",
    "Remnant",
    "SessionBreaks",
    "SimulatedPilot",
    "Sinusoid",
    "Stick",
    "Timing",
    "Training",
    "carryover_counts",
    "check_name",
    "format_validation_error",
    "is_latin_square",
    "latin_square_problems",
    "load_plan",
    "parse_plan",
    "plan_sha256",
    "resolve_plan_path",
    "shipped_plans",
    "williams_design",
]
