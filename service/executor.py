"""Mission execution: items -> legs -> shaping -> planning window -> path-following controller.

Start: the mission's items become legs (``flightplan``), the legs shaping
targets (``planner.shaping``: fly-by arcs of radius >= R_min, fly-over turns,
helices where a leg is steeper than the flight-path limit, a lead-in from the
vehicle's pose), whose evenly spaced samples stream into the window planner as
the path variable advances (``planner.feeder``). The path starts 2 m ahead of
the vehicle along its heading (the dissertation's initial condition: the
virtual target d_e = 2 m ahead, gamma = 0), delta + 1 m for a longer look-ahead
(d_e(t0) > delta, below (6.36)); with a look-ahead beyond the last item's
acceptance radius it runs on delta past the last way-point (``_run_out``) and
leads the target upstream of a cross current (``_update_lead``).

Speed: the configured speed and DO_CHANGE_SPEED are the surge speed the vehicle
*holds*. The speed profile (5.170) scales u0* by exp(-u3* d_e) and the law holds
d_e at delta, so u0* = speed exp(u3* delta); the start transient (1 - u1* exp(-u2* t))
is kept, entered at the vehicle's own speed when a plan is made under way (a
re-acquisition: ``_ramp_time``). Actuator rate limits (``tau_rate``) narrow the law's
tau limits each tick to the last tau +- rate h.

Growing mission: an upload whose first items equal the running mission (all
fields but ``current``) *extends* it: the new legs are pushed into the shaper
without touching the committed path, provided the shaper's end was not yet
committed. Any other change *restarts*: replanned from the vehicle's pose
through the first leg ahead of it, with a STATUSTEXT.

Reached: a leg is reached inside its acceptance radius once the path variable
is near its anchor (the path point closest to it), or else at the vehicle's
closest approach once the virtual target has passed the anchor (by delta minus the
acceptance radius where the look-ahead is longer: the vehicle trails the target by
~delta, and a navigation fix's jitter must not end the approach 5 m early); an orbit
when the virtual target has completed it. Items are reported strictly in order.

Re-acquisition: a controller state on a singular set (virtual target not
ahead, straight above/below, d_e = 0) replans from the vehicle's pose to the
leg ahead (same rule as a restart, adaptive estimates kept), up to
``reacquire_max`` times per leg; only then the executor reports a Fault and the
service holds. An attitude fault (|theta| > 80 deg) first lets the fallback
level the vehicle (|theta| < 30 deg, at most 20 s), then re-acquires.
"""

from __future__ import annotations

import math
from dataclasses import astuple, dataclass, replace

import numpy as np

from ..control import BacksteppingController, PlannedPath, UnderactuatedGains
from ..control.backstepping import AdaptiveState
from ..control.estimator import EstimatorConfig, OffsetReference, shift_sigma
from ..control.reference import ShiftedReference
from ..control.gains import holding
from ..planner.feeder import SampleFeeder
from ..planner.shaping import MissionShaper, Pose, ShapeLimits, ShapingError, Target
from .mission.flightplan import FlightPlan, Leg, build_plan
from .mission import NAV_COMMANDS, MissionError, MissionItem

__all__ = ["Executor", "ExecutionError", "ItemReached", "Completed", "Fault", "Reacquired", "MissionLimits",
           "extends"]

START_AHEAD = 2.0  # m: a new plan starts this far ahead of the vehicle (and beyond delta: module docstring)
SPEED_STEP = 0.05  # m/s: the law's speed-dependent tau limits are taken in these steps
LEAD_TAU = 10.0  # s: time constant of the current lead (``_update_lead``)
LEAD_SPEED = 0.8  # x the held speed: below it the lead is held (starts, the fins barely bite)
LEVEL_PITCH = math.radians(30.0)
LEVEL_TIMEOUT = 20.0  # s


class ExecutionError(RuntimeError):
    pass


@dataclass(frozen=True)
class ItemReached:
    seq: int
    distance: float = 0.0  # from the vehicle to the item's point when reported


@dataclass(frozen=True)
class Completed:
    pass


@dataclass(frozen=True)
class Fault:
    reason: str


@dataclass(frozen=True)
class Reacquired:
    seq: int
    reason: str
    count: int


@dataclass(frozen=True)
class MissionLimits:
    """What the mission stage needs to know about the vehicle and the operator's rules."""

    turn_radius: float = 5.0  # R_min, m
    max_climb_deg: float = 25.0
    spacing: float = 3.0
    acceptance: float = 2.0  # m, for items with param2 = 0
    max_first_distance: float = 1000.0  # m (PX4 MIS_DIST_1WP)
    reacquire_max: int = 3  # per leg
    home_rule: str = "auto"
    max_speed: float = math.inf

    @property
    def shape_limits(self) -> ShapeLimits:
        return ShapeLimits(turn_radius=self.turn_radius, max_climb_deg=self.max_climb_deg, spacing=self.spacing)


def _same(a: MissionItem, b: MissionItem) -> bool:
    """Equal in every field but ``current``; NaN equals NaN (e.g. param4 'default yaw')."""
    ta, tb = astuple(replace(a, current=0)), astuple(replace(b, current=0))
    return all(x == y or (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y))
               for x, y in zip(ta, tb))


def extends(old, new) -> bool:
    """True if ``new`` is ``old`` with items appended (the growing-mission rule)."""
    return len(new) > len(old) and all(_same(a, b) for a, b in zip(old, new))


def _target(leg: Leg, key: int) -> Target:
    return Target(ned=leg.ned, key=key, acceptance=leg.acceptance, pass_radius=leg.pass_radius, through=leg.through,
                  orbit_turns=leg.orbit_turns, orbit_radius=leg.orbit_radius)


class Executor:
    def __init__(self, lumped: dict, gains: UnderactuatedGains, disturbance_bound=(1.0,) * 6, window: int = 7,
                 kind: str = "bspline", limits: MissionLimits | None = None, speed: float | None = None,
                 tau_limits=None, offsets: EstimatorConfig | None = None, roll: str = "actuated", tau_rate=None,
                 limits_at=None):
        self.lumped, self.base_gains, self.bound = lumped, gains, disturbance_bound
        self.limits_at = limits_at  # speed -> tau limits, for actuators whose limits depend on it (fins)
        self._limits_cache: dict = {}
        self._u = 0.0  # the surge speed at the last step (m/s)
        self.tau_rate = None if tau_rate is None else np.asarray(tau_rate, float)  # |dtau/dt| per DOF (vehicle.py)
        self._tau_prev = np.zeros(6)
        self.roll = roll  # "passive" for a vehicle without a roll actuator (control/backstepping.py)
        self.tau_limits = tau_limits  # (lo, hi) per DOF: saturation inside the law, no wind-up (control)
        self.offsets = offsets  # with a navigation filter: the reference absorbs position-fix jumps
        self.saturated_ticks = 0
        self.window, self.kind = window, kind
        self.limits = limits or MissionLimits()
        self.default_speed = speed if speed is not None else gains.speed.u0 * math.exp(-gains.speed.u3 * gains.delta)
        self.speed = self.default_speed
        self.commanded_speed: float | None = None  # DO_CHANGE_SPEED as a command: held until the next one
        self.running = False
        self.items: tuple = ()
        self.home = None
        self.legs: list[Leg] = []
        self.next_leg = 0  # index into legs of the next not-yet-reached one
        self.last = None  # latest diagnostics
        self.current_seq = 0
        self.reacquisitions = 0
        self.notes: list[str] = []

    # -- checks ----------------------------------------------------------------
    def plan(self, items, home, first_seq: int = 0, start_ned=(0.0, 0.0, 0.0)) -> FlightPlan:
        L = self.limits
        return build_plan(items, home, first_seq=first_seq, home_rule=L.home_rule, acceptance=L.acceptance,
                          turn_radius=L.turn_radius, speed=self.default_speed, start_ned=start_ned,
                          max_speed=L.max_speed)

    def check(self, items, home) -> None:
        """The whole item sequence at upload (DO_JUMP targets, speeds against the vehicle's limit, the
        expansion bound): MissionError with the code and reason. Every leg that builds has a flyable
        shape, so the geometry itself is not refused; a mission without navigation items is stored
        and refused at start."""
        if any(it.command in NAV_COMMANDS for it in items):
            self.plan(items, home)

    # -- start / stop ---------------------------------------------------------
    def start(self, items, home, t: float, eta, first_seq: int = 0) -> None:
        eta = np.asarray(eta, float)
        self._tau_prev = np.zeros(6)  # the actuators are idle when a mission starts (HOLD / disarmed)
        self._u = 0.0  # and the vehicle is taken as at rest: the speed ramp starts from its floor
        try:
            fp = self.plan(items, home, first_seq, tuple(eta[:3]))
        except MissionError as e:
            raise ExecutionError(str(e)) from None
        d = float(np.linalg.norm(np.array(fp.legs[0].ned) - eta[:3]))
        if d > self.limits.max_first_distance:
            raise ExecutionError(f"first way-point (item {fp.legs[0].seq}) is {d:.0f} m away, limit "
                                 f"{self.limits.max_first_distance:.0f} m (mission.max_first_distance): wrong home?")
        self.items, self.home = tuple(items), home
        self.speed = self.commanded_speed if self.commanded_speed is not None else self.default_speed
        self._limits_for_speed()
        self._new_plan(fp, t)
        self.reacquisitions = 0
        self.flown, self.t_start, self._last_pos = 0.0, t, eta[:3].copy()
        self._plan_from(0, t, eta, None)

    def _new_plan(self, fp: FlightPlan, t: float) -> None:
        """Per-plan state: legs, notes, pending speed changes, re-acquisition counts."""
        self.legs, self.notes = fp.legs, fp.notes
        self._speed_queue: list = []
        self._queue_changes(fp.initial_speed, t)
        self._reacq: dict[int, int] = {}

    def _plan_from(self, k: int, t: float, eta, keep: AdaptiveState | None) -> None:
        """Shape legs[k:] from the vehicle's pose and restart path following on it; if that fails the
        execution stays stopped (ExecutionError), never half-replaced."""
        self.running = False
        eta = np.asarray(eta, float)
        psi = float(eta[5])
        ahead = max(START_AHEAD, self.base_gains.delta + 1.0)
        start = eta[:3] + ahead * np.array([math.cos(psi), math.sin(psi), 0.0])
        shaper = MissionShaper(self.limits.shape_limits, Pose(tuple(start), psi))
        targets = [_target(self.legs[j], j) for j in range(k, len(self.legs))]
        try:
            self.feeder = SampleFeeder(shaper, targets, self.kind, self.window, run_out=self._run_out())
        except (ValueError, ShapingError) as e:
            raise ExecutionError(f"cannot plan the mission: {e}") from e
        self.path_ref = PlannedPath(self.feeder.path)
        self.ref = self.path_ref if self.offsets is None else OffsetReference(self.path_ref, self.offsets)
        self._offset_ref = self.ref if self.offsets is not None else None
        self.lead = None
        if self._long_look_ahead(self.limits.acceptance):
            self.ref = self.lead = ShiftedReference(self.ref)
        self.ctrl = BacksteppingController(holding(self.base_gains, self.speed), self.lumped, self.bound,
                                           self.tau_limits, self.roll)
        fresh = self.ctrl.initial_state(0.0, 0.0)  # estimates start at the nominal values
        self.state = fresh if keep is None else replace(keep, sigma=0.0)
        self.t0 = t - self._ramp_time()
        self.next_leg = k
        self._closest = math.inf
        self._levelling_since = None
        self.running = True
        self.current_seq = self.legs[k].seq

    def _run_out(self) -> float:
        """How far the path runs on past the last way-point (planner.feeder): delta, where the vehicle
        would otherwise stop outside the item's acceptance radius (a look-ahead of metres); 0 for
        an orbit or a surfacing at the end, and where delta is inside the radius or a sample spacing."""
        last = self.legs[-1]
        return (0.0 if last.terminal or last.orbit_turns > 0 or not self._long_look_ahead(last.acceptance)
                else self.base_gains.delta)

    def _long_look_ahead(self, acceptance: float) -> bool:
        """delta beyond an acceptance radius and a sample spacing (a fin-steered vehicle)."""
        return self.base_gains.delta > max(acceptance, self.limits.spacing)

    def _trail(self, leg: Leg, s_pass: float) -> float:
        """How far (in sigma) past a leg's anchor the target is when the vehicle, ~delta behind it,
        can be inside the radius: (delta - acceptance) / |p_d'| there; 0 for a short look-ahead."""
        if not self._long_look_ahead(leg.acceptance):
            return 0.0
        t = self.path_ref.at(min(s_pass, self.path_ref.sigma_range[1]))[1]
        return (self.base_gains.delta - leg.acceptance) / max(math.sqrt(t[0] ** 2 + t[1] ** 2 + t[2] ** 2), 1e-6)

    def _ramp_time(self) -> float:
        """Where on the start ramp (1 - u1* exp(-u2* t)) of (5.170) a new plan begins: at the vehicle's
        own speed (0 from rest or below u1*'s floor; the ramp done at the held speed), so a plan made
        under way (a re-acquisition) does not halve the target's speed at once."""
        sp = self.ctrl.gains.speed
        ratio = min(self._u / self.speed, 1.0) if self.speed > 0 else 0.0
        if ratio <= 1.0 - sp.u1:
            return 0.0
        return 30.0 / sp.u2 if ratio >= 1.0 - 1e-12 else -math.log((1.0 - ratio) / sp.u1) / sp.u2  # exp(-30): done

    def stop(self) -> None:
        self.running = False

    # -- speed ----------------------------------------------------------------
    def _queue_changes(self, changes, t: float) -> None:
        for ch in changes:
            self._speed_queue.append((ch, t + ch.delay))

    def _apply_speed(self, speed: float | None) -> None:
        self.speed = self.default_speed if speed is None else speed
        self._limits_for_speed()
        if self.running:
            self.ctrl.gains = holding(self.ctrl.gains, self.speed)
            self.ctrl.tau_limits = self.tau_limits

    def _limits_for_speed(self) -> None:
        if self.limits_at is not None:
            self.tau_limits = self.limits_at(self.speed)

    def set_speed(self, speed: float) -> None:
        """DO_CHANGE_SPEED as a command: the held speed from now on (also for a mission started later)."""
        self.commanded_speed = speed
        self._apply_speed(speed)

    def _run_speed_queue(self, t: float, pos) -> None:
        if not self._speed_queue:
            return
        nxt = self.legs[self.next_leg].ned if self.next_leg < len(self.legs) else None
        keep = []
        for ch, due in self._speed_queue:
            near = ch.distance <= 0 or (nxt is not None and math.dist(pos, nxt) <= ch.distance)
            if t >= due and near:
                self._apply_speed(ch.speed)
            else:
                keep.append((ch, due))
        self._speed_queue = keep

    # -- mission changes while running ------------------------------------------
    def update_mission(self, items, home, t: float, eta) -> str | None:
        """Apply a new mission to a running execution; returns a status text, if any."""
        if not self.running:
            self.items, self.home = tuple(items), home
            return None
        old = self.items
        if len(items) == len(old) and all(_same(a, b) for a, b in zip(old, items)):
            return None  # the identical mission again: nothing changes (sigma and estimates kept)
        if extends(old, items) and not any(leg.terminal or leg.orbit_unlimited for leg in self.legs[-1:]):
            try:
                fp = self.plan(items, home, start_ned=tuple(np.asarray(eta, float)[:3]))
            except MissionError:
                fp = None
            n = len(self.legs)
            if fp is not None and fp.legs[:n] == self.legs[:n] and len(fp.legs) > n:
                new = fp.legs[n:]
                if self.feeder.extend([_target(leg, n + j) for j, leg in enumerate(new)]):
                    self.items = tuple(items)
                    self.legs = self.legs[:n] + new
                    self.feeder.run_out = self._run_out()
                    return f"mission extended to {len(items)} items"
        eta = np.asarray(eta, float)
        try:
            fp = self.plan(items, home, start_ned=tuple(eta[:3]))
        except MissionError as e:
            self.running = False
            self.items, self.home = tuple(items), home
            return f"mission changed while running: {e}; holding"
        self.items, self.home = tuple(items), home
        self._new_plan(fp, t)
        k = self._first_ahead(eta)
        try:
            self._plan_from(k, t, eta, self.state)
        except ExecutionError as e:
            return f"mission changed while running: {e}; holding"
        return f"mission changed while running: restarting at item {self.legs[k].seq}"

    def set_current(self, seq: int, t: float, eta) -> str | None:
        try:
            fp = self.plan(self.items, self.home, seq, tuple(np.asarray(eta, float)[:3]))
        except MissionError as e:
            return str(e)
        if self.running:
            self._new_plan(fp, t)
            try:
                self._plan_from(0, t, eta, self.state)
            except ExecutionError as e:
                return f"{e}; holding"
        self.current_seq = fp.legs[0].seq
        return None

    def _first_ahead(self, eta) -> int:
        pos, psi = np.asarray(eta[:3], float), float(eta[5])
        pts = np.array([leg.ned for leg in self.legs])
        k = int(np.argmin(np.linalg.norm(pts - pos, axis=1)))
        ahead = (pts[k] - pos)[:2] @ [math.cos(psi), math.sin(psi)]
        return min(k + 1, len(self.legs) - 1) if ahead < 0 else k

    # -- control step -----------------------------------------------------------
    def _reach_sigma(self, k: int) -> float | None:
        """Sigma at which leg k counts as passed (its anchor; the end of its orbit)."""
        s = self.feeder.anchors.get(k)
        if s is None:
            return None
        leg = self.legs[k]
        if leg.orbit_turns > 0:
            r = max(abs(leg.orbit_radius), self.limits.turn_radius)
            s += leg.orbit_turns * 2.0 * math.pi * r / self.limits.spacing
        return s

    def step(self, t: float, eta, nu, h: float):
        """One control period: tau and the events it produced. With actuator rate limits the law's
        limits are narrowed to the last tau +- rate h (clipped like saturation: no wind-up). With
        speed-dependent actuators (fins, a propeller's advance number) the law's limits are those
        at the vehicle's own surge speed, so its saturation and its frozen adaptation are true."""
        lim = self.tau_limits
        if self.limits_at is not None and self.running:
            lim = self._limits_now(float(nu[0]))
            self.ctrl.tau_limits = lim
        if self.tau_rate is not None:
            lo, hi = lim if lim is not None else (np.full(6, -np.inf), np.full(6, np.inf))
            r = self.tau_rate * h
            prev = np.minimum(np.maximum(self._tau_prev, lo), hi)  # a fallback's tau may lie outside
            self.ctrl.tau_limits = (np.maximum(lo, prev - r), np.minimum(hi, prev + r))
        tau, events = self._step(t, eta, nu, h)
        self._tau_prev = np.asarray(tau, float)
        self._u = float(nu[0])
        return tau, events

    def _limits_now(self, u: float):
        """limits_at the surge speed, in 0.05 m/s steps (cached), at least one step."""
        k = max(1, round(abs(u) / SPEED_STEP))
        lim = self._limits_cache.get(k)
        if lim is None:
            lim = self._limits_cache[k] = self.limits_at(k * SPEED_STEP)
        return lim

    def _update_lead(self, nu, h: float) -> None:
        """The current lead of a long look-ahead. The law points the body at the target, so a vehicle
        whose ground velocity has a sway part v_c the hull does not make itself (crabbing into a
        cross current) sits delta v_c / U beside the path once its velocity is along it. The target
        is moved the other way, across the path at the target, by that amount (at most delta / 2),
        low-passed with LEAD_TAU and held while the vehicle is below LEAD_SPEED x the held speed;
        then the vehicle itself runs on the path. v_c is the sway minus the steady-turn slip."""
        u = float(nu[0])
        if u < LEAD_SPEED * self.speed:
            return
        delta = self.base_gains.delta
        lo, hi = self.path_ref.sigma_range
        _, (tx, ty, _), _ = self.path_ref.at(min(max(self.state.sigma, lo), hi))
        hxy = math.hypot(tx, ty)
        goal = (0.0, 0.0, 0.0)
        if hxy > 1e-9:
            v = float(nu[1]) - self._slip(u, float(nu[5]))
            o = -min(max(delta * v / self.speed, -0.5 * delta), 0.5 * delta)
            goal = (-o * ty / hxy, o * tx / hxy, 0.0)  # o along the path's starboard normal
        k = min(1.0, h / LEAD_TAU)
        self.lead.shift = tuple(a + k * (g - a) for a, g in zip(self.lead.shift, goal))

    def _slip(self, u: float, r: float) -> float:
        """Water-relative sway of a steady turn at (u, r), from the sway balance of (3.49):
        m1 u r + d2 v + d_v |v| v = 0 (service/vehicle.py uses the same balance for R_min)."""
        L = self.lumped
        f = L["m1"] * u * r
        a, b = L["d_v"], L["d2"]
        mag = (-b + math.sqrt(b * b + 4.0 * a * abs(f))) / (2.0 * a) if a > 0 else abs(f) / b
        return -math.copysign(mag, f)

    def _step(self, t: float, eta, nu, h: float):
        events = []
        if self.lead is not None:
            self._update_lead(nu, h)
        tau, self.state, d = self.ctrl.step(t - self.t0, eta, nu, self.state, self.ref, h)
        self.last = d
        if d.fault:
            return self._on_fault(t, eta, tau, d.fault, events)
        self._levelling_since = None
        if d.saturated:
            self.saturated_ticks += 1
        self.feeder.update(self.state.sigma)
        self.path_ref.final = self.feeder.finished
        pos = np.asarray(eta[:3], float)
        self.flown += float(np.linalg.norm(pos - self._last_pos))
        self._last_pos = pos
        sigma = self.state.sigma
        while self.next_leg < len(self.legs):
            k = self.next_leg
            leg = self.legs[k]
            s_pass = self._reach_sigma(k)
            if s_pass is None:
                break
            dist = float(np.linalg.norm(np.array(leg.ned) - pos))
            if leg.orbit_turns > 0:
                reached = passed = sigma >= s_pass
            else:
                # arrived at the path's end the vehicle comes no closer: every leg the target passed is flown
                passed = sigma >= s_pass and (sigma >= s_pass + self._trail(leg, s_pass) or d.arrived)
                near = sigma >= s_pass - leg.acceptance / self.limits.spacing - 1.0
                reached = (near and leg.acceptance > 0 and dist <= leg.acceptance) or (
                    passed and (dist > self._closest + 1e-6 or d.arrived))
            if not reached:
                self._closest = min(self._closest, dist) if passed else math.inf
                break
            if leg.report:
                events.append(ItemReached(leg.seq, dist))
            self._queue_changes(leg.speed_changes, t)
            self.next_leg += 1
            self._closest = math.inf
            if self.next_leg < len(self.legs):
                self.current_seq = self.legs[self.next_leg].seq
        self._run_speed_queue(t, pos)
        if self.next_leg >= len(self.legs):
            self.running = False
            events.append(Completed())
        return tau, events

    def correct(self, shift=None, jump=None) -> None:
        """The navigation filter moved the position estimate: the virtual target moves with it
        (sigma by the along-track part of ``shift``; a fix ``jump`` also shifts the path by its
        cross-track part, blended out ahead - control.estimator), so the law sees no step."""
        if not self.running:
            return
        if shift is not None:
            self.state = replace(self.state, sigma=shift_sigma(self.ref, self.state.sigma, shift))
        if jump is not None and self._offset_ref is not None:
            self.state = replace(self.state, sigma=self._offset_ref.absorb(self.state.sigma, jump))

    def _on_fault(self, t, eta, tau, reason: str, events):
        eta = np.asarray(eta, float)
        k = min(self.next_leg, len(self.legs) - 1)
        if abs(eta[4]) > LEVEL_PITCH:  # let the fallback level the vehicle first
            if self._levelling_since is None:
                self._levelling_since = t
            if t - self._levelling_since <= LEVEL_TIMEOUT:
                return tau, events
        n = self._reacq.get(k, 0)
        if n >= self.limits.reacquire_max:
            self.running = False
            events.append(Fault(f"{reason} (after {n} re-acquisitions at item {self.legs[k].seq})"))
            return tau, events
        self._reacq[k] = n + 1
        self.reacquisitions += 1
        try:
            self._plan_from(k, t, eta, self.state)
        except ExecutionError as e:
            self.running = False
            events.append(Fault(f"{reason}; re-acquisition failed: {e}"))
            return tau, events
        events.append(Reacquired(self.legs[self.next_leg].seq, reason, n + 1))
        return tau, events
