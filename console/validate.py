"""Pure validation of the stairs form: what the operator typed → SI values or one clear message.

Each field is checked on its own against the robot profile (the ranges an
operator can fix in that field); what needs the fields together (falling
backward, flipper ranges, ...) is the plan's job: :func:`local_plan` runs
``robot_agent.laws.plan.plan`` on the form so the preview shows it while typing.
The agent re-checks everything on SetStairs; its Ack is the authority.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from robot_agent.laws.plan import Plan, plan
from shared.messages import Direction, PlanPreview
from shared.profiles import ProfileError, RobotProfile, StairProfile, field_range, stairs_from_values
from shared.robot_geometry import longest_pitch

# The stair profile's own field ranges, read off its field specs (shared.profiles.StairProfile):
# the very ranges stairs_from_values checks the agent's SetStairs with. Form units = file units.
PITCH_RANGE_MM = field_range(StairProfile, "pitch")
STEPS_RANGE = field_range(StairProfile, "steps")


@dataclass(frozen=True)
class FieldResult:
    """One field's verdict: ``value`` in SI (None when invalid) and the message when not."""

    value: float | int | None
    error: str = ""

    @property
    def ok(self) -> bool:
        return self.value is not None


def _number(text: str, what: str, unit: str, example: str) -> tuple[float | None, str]:
    raw = text.strip()
    if not raw:
        return None, f"{what} is empty; type a number of {unit}, e.g. {example}"
    try:
        value = float(raw)
    except ValueError:
        return None, f"{what} {raw!r} is not a number; type a number of {unit}, e.g. {example}"
    if not math.isfinite(value):
        return None, f"{what} {raw!r} is not a finite number; type a number of {unit}, e.g. {example}"
    return value, ""


def check_incline(text: str, robot: RobotProfile) -> FieldResult:
    """Inclination θs typed in degrees → rad, within the robot's method range."""
    value, err = _number(text, "inclination", "degrees", "30")
    if value is None:
        return FieldResult(None, err)
    lo, hi = math.degrees(robot.controller.incline_min), math.degrees(robot.controller.incline_max)
    if not lo <= value <= hi:
        return FieldResult(None, f"inclination {value:g}° is outside {robot.name}'s range {lo:g}° to {hi:g}°")
    return FieldResult(math.radians(value))


def check_pitch(text: str, robot: RobotProfile) -> FieldResult:
    """Step pitch p typed in millimetres → m: a stair's range, and L ≥ 2p for this robot."""
    value, err = _number(text, "pitch", "millimetres", "200")
    if value is None:
        return FieldResult(None, err)
    lo, hi = PITCH_RANGE_MM
    if not lo <= value <= hi:
        return FieldResult(None, f"pitch {value:g} mm is outside {lo:g} to {hi:g} mm")
    longest = longest_pitch(robot) * 1000.0  # L ≥ 2p, as the plan checks it
    if value > longest + 1e-9:
        return FieldResult(None, f"pitch {value:g} mm is too long for {robot.name}: its length "
                                 f"{2 * longest:.0f} mm spans at most {longest:.0f} mm (L ≥ 2p)")
    return FieldResult(value / 1000.0)


def check_steps(text: str) -> FieldResult:
    """Number of steps n, a whole number 1-200."""
    raw = text.strip()
    lo, hi = STEPS_RANGE
    if not raw:
        return FieldResult(None, f"steps is empty; type a whole number {lo}-{hi}, e.g. 4")
    try:
        value = int(raw)
    except ValueError:
        return FieldResult(None, f"steps {raw!r} is not a whole number; type {lo}-{hi}, e.g. 4")
    if not lo <= value <= hi:
        return FieldResult(None, f"steps {value} is outside {lo}-{hi}")
    return FieldResult(value)


def check_direction(text: str) -> FieldResult:
    try:
        return FieldResult(Direction(text.strip().lower()))  # type: ignore[arg-type]
    except ValueError:
        return FieldResult(None, f"direction {text!r} is not allowed; use ascend or descend")


@dataclass(frozen=True)
class StairsForm:
    """The form's values in SI: inclination θs (rad), pitch p (m), steps n, direction."""

    incline_rad: float
    pitch_m: float
    steps: int
    direction: Direction

    def same_stairs(self, incline_rad: float, pitch_m: float, steps: int) -> bool:
        """Whether these are the stairs given (to display precision: 0.01°, 0.1 mm)."""
        return (abs(math.degrees(self.incline_rad - incline_rad)) < 0.01
                and abs(self.pitch_m - pitch_m) < 1e-4 and self.steps == steps)


def check_form(incline: str, pitch: str, steps: str, direction: str,
               robot: RobotProfile) -> tuple[StairsForm | None, dict[str, str]]:
    """All fields: (the form in SI, {}) or (None, {field: message}) naming each bad field."""
    results = {
        "incline": check_incline(incline, robot),
        "pitch": check_pitch(pitch, robot),
        "steps": check_steps(steps),
        "direction": check_direction(direction),
    }
    errors = {name: r.error for name, r in results.items() if not r.ok}
    if errors:
        return None, errors
    return StairsForm(results["incline"].value, results["pitch"].value,  # type: ignore[arg-type]
                      results["steps"].value, results["direction"].value), {}  # type: ignore[arg-type]


def numbers_of(incline: str, pitch: str, steps: str, direction: str) -> StairsForm | None:
    """The fields as plain numbers whatever the robot allows (None if one is not a number), so
    the preview can show the plan's own reasons for stairs the field checks already refuse."""
    try:
        values = float(incline), float(pitch), int(steps.strip())
        way = Direction(direction.strip().lower())
    except ValueError:
        return None
    if not all(math.isfinite(v) for v in values):
        return None
    return StairsForm(math.radians(values[0]), values[1] / 1000.0, values[2], way)


def local_plan(robot: RobotProfile, form: StairsForm) -> Plan | PlanPreview:
    """The plan the robot would make of the form (robot_agent.laws.plan), or a refused
    preview when the values are not even stairs (a ProfileError)."""
    try:
        stairs = stairs_from_values(math.degrees(form.incline_rad), form.pitch_m * 1000.0, form.steps,
                                    name="console")
    except ProfileError as exc:
        return PlanPreview(feasible=False, reasons=[str(exc)], incline_rad=form.incline_rad, pitch_m=form.pitch_m,
                           steps=form.steps, ascend=None, descend=None)
    return plan(robot, stairs, form.direction)


def local_preview(robot: RobotProfile, form: StairsForm) -> PlanPreview:
    """:func:`local_plan` as the wire's PlanPreview (what the agent's Ack carries)."""
    result = local_plan(robot, form)
    return result if isinstance(result, PlanPreview) else result.preview()
