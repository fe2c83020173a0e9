"""Progress on the flight from internal sensors: the step-edge signature, slip, the stair check.

Pure functions, one per estimator (docs/estimation.md, "Progress on the flight"),
and :class:`ProgressMonitor`, the per-phase bookkeeping that feeds them. Only
internal sensors: the estimate's 20 ms body acceleration (IMU), its pitch
(attitude filter) and the belt odometry (track encoders). SI: m, rad, s, g.

* **Edge event** (:func:`is_edge_event`): each time a part of the outline
  meets or leaves a nosing the contact changes and the body takes a short
  transient; on the paper's flights the 20 ms body acceleration rises from its
  noise floor (median 0.004 g for Kenaf's IMU) to 0.01–0.09 g at each one.
* **Slip** (:func:`slip_suspected`): on the flight the robot always meets the
  next nosing within one edge spacing p of true travel, so belts that run
  longer than the slip travel with neither an edge event nor a change of
  pitch are not moving the robot.
* **Stair check** (:func:`steady_incline`, :func:`stair_mismatch`): lying on
  the nosings the body's pitch is the flight's inclination; where it stays
  within a band over a stretch of travel it measures it.
"""

from __future__ import annotations

import math
from collections import deque

# An edge event: the 20 ms mean body acceleration above this many times the noise of that
# mean (σ_a/√N per axis, N = 4 samples at 200 Hz) and above EDGE_EVENT_MIN_G. Kenaf: σ_a =
# 300 µg/√Hz·√200 Hz = 4.2 mg per sample, 2.1 mg for the mean; its norm over three axes
# has a median of 3.8 mg while driving: 0.010 g is 2.6 times that, and nosing contacts
# reach 0.011–0.088 g (paper flights, lockstep).
EDGE_EVENT_MIN_G = 0.010
EDGE_EVENT_NOISE_FACTOR = 4.0
# Events closer than this in belt travel are one (one contact change rings for a few ticks).
EDGE_EVENT_SEPARATION_M = 0.005
# Slip: belts that run this many edge spacings p (belt travel) with no progress signature
# are slipping. Every part of the outline meets the next nosing within p of true travel, so
# a robot that progresses shows a signature within p of belt travel plus its slip; 1.25 p
# allows a slip of 20 % of the belt travel. The longest stretches without one measured on
# the paper's flights (120 lockstep missions, seeds 0-19): 203 mm of belt at 30°/200 mm and
# 30°/300 mm, 171 mm at 45°/200 mm — under 250 and 375 mm.
SLIP_TRAVEL_FACTOR = 1.25
# Slip-corrected travel: the edge events repeat with the edge spacing p of *true* travel (every
# part of the outline meets each nosing in turn), so their period in belt travel, P, gives the
# share of the belt travel that was progress, p/P. Candidates P from p to p/(1 − MAX_SLIP_SHARE)
# in steps of EDGE_PERIOD_STEP_M; each pair of events whose spacing is within a Gaussian of
# EDGE_PERIOD_SIGMA_M of P (or 2P, with twice the width) scores; the best P counts if its score
# reaches EDGE_PERIOD_MIN_SCORE (about three pairs matched). MAX_SLIP_SHARE bounds what the
# correction may take off: the simulator's belts slip 3 % at 30° and 11 % at 45° in normal
# climbing (odometry against the true travel).
MAX_SLIP_SHARE = 0.15
EDGE_PERIOD_STEP_M = 0.001
EDGE_PERIOD_SIGMA_M = 0.004
EDGE_PERIOD_MIN_SCORE = 3.0
# The slip correction may hold eq. (14)'s switch back by at most this share of its lead h/sin θs.
CORRECTION_CAP_OF_LEAD = 0.5
# A new share is taken only when two estimates in a row agree within this.
SHARE_AGREEMENT = 0.02
# Only events this strong enter the period (the weakest contacts ring irregularly).
EDGE_PERIOD_EVENT_G = 0.015
# A change of pitch of this much since the last signature is progress too (the body
# moving over something).
PROGRESS_PITCH_RAD = math.radians(0.5)
# Stair check: the pitch is "steady" when it stays within STAIR_STEADY_BAND_RAD over the
# last STAIR_WINDOW_M of belt travel; a steady pitch that differs from the entered
# inclination by more than the tolerance (the plan's e_p) for STAIR_DEBOUNCE_S is a
# mismatch. On the paper's flights the steady pitch of normal climbing is within 0.45°
# of θs (lockstep, default noise).
STAIR_WINDOW_M = 0.04
STAIR_STEADY_BAND_RAD = math.radians(0.5)
STAIR_DEBOUNCE_S = 0.5
# Only a steady pitch above this share of the entered θs measures the flight: below it the body
# is climbing the first riser (pitch-up ascend) or leaving the lowest edge (the end of normal
# climbing-down, where Quince's pitch rests at 13° on the way to eq. 29's switch), not lying on
# the nosings.
STAIR_ON_FLIGHT_SHARE = 0.5


def edge_event_threshold_g(accel_noise_density: float, imu_rate_hz: float, g: float = 9.80665) -> float:
    """The 20 ms body acceleration (g) above which a sample is an edge event: EDGE_EVENT_NOISE_FACTOR
    times the noise of a 20 ms mean, at least EDGE_EVENT_MIN_G."""
    per_sample = accel_noise_density * math.sqrt(imu_rate_hz)
    n = max(1, round(0.02 * imu_rate_hz))
    return max(EDGE_EVENT_MIN_G, EDGE_EVENT_NOISE_FACTOR * per_sample / math.sqrt(n) / g)


def is_edge_event(accel_g: float, threshold_g: float) -> bool:
    """A nosing contact's transient: the 20 ms body acceleration above the threshold."""
    return accel_g > threshold_g


def edge_period(events_m: list[float] | tuple[float, ...], pitch_m: float) -> float | None:
    """The period (m of belt travel) with which the edge events repeat, or None where the events
    do not show one: the candidate P in [p, p/(1 − MAX_SLIP_SHARE)] that the most event pairs
    are P (or 2P) apart, scored with a Gaussian kernel (the constants above)."""
    n = len(events_m)
    if n < 3:
        return None
    hi = pitch_m / (1.0 - MAX_SLIP_SHARE)
    gaps = [events_m[j] - events_m[i] for i in range(n) for j in range(i + 1, n)
            if 0.9 * pitch_m <= events_m[j] - events_m[i] <= 2.1 * hi]
    if not gaps:
        return None
    best, best_score = None, 0.0
    k = 0
    while True:
        period = pitch_m + k * EDGE_PERIOD_STEP_M
        if period > hi + 1e-12:
            break
        k += 1
        score = 0.0
        for gap in gaps:
            for mult in (1.0, 2.0):
                z = (gap - mult * period) / (mult * EDGE_PERIOD_SIGMA_M)
                if -4.0 < z < 4.0:
                    score += math.exp(-0.5 * z * z)
        if score > best_score:
            best, best_score = period, score
    if best is None or best_score < EDGE_PERIOD_MIN_SCORE:
        return None
    if best > hi - 2.5 * EDGE_PERIOD_STEP_M:
        return None  # at the edge of the believable slip: a best fit there is spurious pairs, not a period
    return best


def progress_share(period_m: float | None, pitch_m: float) -> float:
    """The share of belt travel that was progress: p / P, 1 where no period is known (clamped to
    [1 − MAX_SLIP_SHARE, 1])."""
    if period_m is None or period_m <= 0.0:
        return 1.0
    return max(1.0 - MAX_SLIP_SHARE, min(1.0, pitch_m / period_m))


def slip_corrected_travel(belt_travel_m: float, share: float) -> float:
    """Travel over the flight (m): the belt travel times the share that was progress."""
    return belt_travel_m * share


def capped_share(share: float, belt_travel_m: float, cap_m: float) -> float:
    """The share with its correction bounded: belt × share is never less than belt − cap (m).
    The agent's cap is half eq. (14)'s switch lead h/sin θs (CORRECTION_CAP_OF_LEAD): a wrong
    period can hold the switch back by at most that, so the centre of gravity is still half the
    lead short of the top edge when pitch-down ascend begins."""
    if belt_travel_m <= cap_m:
        return share  # belt × share ≥ 0 ≥ belt − cap already
    return max(share, 1.0 - cap_m / belt_travel_m)


def slip_travel_limit(pitch_m: float) -> float:
    """Belt travel (m) with no progress signature after which the belts are slipping: SLIP_TRAVEL_FACTOR p."""
    return SLIP_TRAVEL_FACTOR * pitch_m


def slip_suspected(belt_since_signature_m: float, limit_m: float) -> bool:
    """The belts ran more than the slip travel since the last progress signature."""
    return belt_since_signature_m > limit_m


def steady_incline(pitches: list[float] | tuple[float, ...] | deque[float], band_rad: float) -> float | None:
    """The flight's inclination measured by a pitch window (rad): its mean where it stays within
    the band, else None."""
    if not pitches:
        return None
    lo, hi = min(pitches), max(pitches)
    if hi - lo > band_rad:
        return None
    return sum(pitches) / len(pitches)


def stair_mismatch(measured_rad: float | None, entered_rad: float, tolerance_rad: float) -> bool:
    """The measured inclination differs from the entered one by more than the tolerance."""
    return measured_rad is not None and abs(measured_rad - entered_rad) > tolerance_rad


def mismatch_text(measured_rad: float, entered_rad: float) -> str:
    """The operator's words: ``stairs measure 35.2°, entered 30.0°``."""
    return f"stairs measure {math.degrees(measured_rad):.1f}°, entered {math.degrees(entered_rad):.1f}°"


class ProgressMonitor:
    """Per-phase bookkeeping for the functions above (reset at each climbing phase).

    ``update`` once per tick with the estimate's accel_g, pitch and odometry
    distance, and whether the belts were driven; it keeps the edge events (belt
    travel in the phase at each), the belt travel since the last progress
    signature, and the pitch over the last STAIR_WINDOW_M of travel.
    """

    def __init__(self, threshold_g: float) -> None:
        self.threshold_g = threshold_g
        self.pitch_m = 0.0
        self.reset(0.0, 0.0)

    def reset(self, distance_m: float, pitch_rad: float, pitch_m: float | None = None) -> None:
        if pitch_m is not None:
            self.pitch_m = pitch_m  # the entered edge spacing p, for the period
        self.events: list[float] = []  # belt travel in the phase (m, unsigned) at each edge event
        self.strong: list[float] = []  # those at least EDGE_PERIOD_EVENT_G
        self.share = 1.0  # progress_share of the strong events' period
        self._candidate: float | None = None
        self._d0 = self._last_d = distance_m
        self.travel_m = 0.0  # belt travel in the phase (m, unsigned)
        self.since_signature_m = 0.0
        self._signature_pitch = pitch_rad
        self._window: deque[tuple[float, float]] = deque()
        self._pitches: deque[float] = deque()

    def update(self, distance_m: float, pitch_rad: float, accel_g: float, driven: bool = True) -> None:
        """One tick. ``driven``: the belts were commanded to run (the transients of stopping and
        starting are no progress)."""
        step = abs(distance_m - self._last_d)
        self._last_d = distance_m
        self.travel_m += step
        if not driven:
            return
        event = is_edge_event(accel_g, self.threshold_g)
        if event and (not self.events or self.travel_m - self.events[-1] > EDGE_EVENT_SEPARATION_M):
            self.events.append(self.travel_m)
        if accel_g > EDGE_PERIOD_EVENT_G and (not self.strong or self.travel_m - self.strong[-1] > EDGE_EVENT_SEPARATION_M):
            self.strong.append(self.travel_m)
            if self.pitch_m > 0.0:
                self._update_share(progress_share(edge_period(self.strong, self.pitch_m), self.pitch_m))
        if event or abs(pitch_rad - self._signature_pitch) > PROGRESS_PITCH_RAD:
            self.since_signature_m = 0.0
            self._signature_pitch = pitch_rad
        else:
            self.since_signature_m += step
        if step > 0.0 or not self._window:
            self._window.append((self.travel_m, pitch_rad))
            self._pitches.append(pitch_rad)
            while self._window and self.travel_m - self._window[0][0] > STAIR_WINDOW_M:
                self._window.popleft()
                self._pitches.popleft()

    def _update_share(self, estimate: float) -> None:
        """Take a new share only when two estimates in a row agree within SHARE_AGREEMENT (one
        spurious event moves the best period; the same period found twice is the pattern's)."""
        if self._candidate is not None and abs(estimate - self._candidate) <= SHARE_AGREEMENT:
            self.share = estimate
        self._candidate = estimate

    def measured_incline(self) -> float | None:
        """The steady pitch over the last STAIR_WINDOW_M of travel (None: not steady, or too little travel)."""
        if not self._window or self.travel_m - self._window[0][0] < 0.95 * STAIR_WINDOW_M:
            return None
        return steady_incline(self._pitches, STAIR_STEADY_BAND_RAD)
