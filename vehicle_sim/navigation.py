"""Navigation model: what a vehicle's navigation system reports instead of the exact state.

Sits between the plant and the state estimator / controller (SITL and scenarios).
Pure and seeded: the same profile, seed and call sequence give the same samples.

API
---
``NavModel(profile, seed=0, jumps=()).sample(t, eta, nu) -> NavSample | None``

Call it with the plant's exact state at every control tick (any rate; the times must
increase). A measurement is *taken* at the first call at or after each output instant
(every 1/rate_hz from the first call; ``rate_hz = None``: at every call) and *delivered*
``latency_s`` later: the call that returns it gets ``NavSample(t=stamp, eta, nu, ...)``
with ``stamp`` the time the measurement refers to (= delivery time - latency, up to the
call grid). Between deliveries ``sample`` returns None. If several measurements become due
in one call, the newest is returned (older ones counted in ``dropped``).

Error model per channel (``CHANNELS``: position x/y, depth, roll/pitch, heading, body
velocity u/v/w, body rates p/q/r), per measurement:

* white noise, 1 sigma ``white[channel]``;
* slowly varying bias: first-order Gauss-Markov, stationary 1 sigma ``bias[channel]``,
  correlation time ``bias_tau_s``: b <- exp(-dt/T) b + sigma sqrt(1 - exp(-2 dt/T)) w;
* horizontal position drift between fixes: the integral of a Gauss-Markov drift velocity
  (1 sigma ``drift_mps`` per NED axis, correlation ``drift_tau_s``), i.e. dead reckoning;
* position fixes every ``fix_interval_s`` (0: none): the accumulated drift is replaced by
  the fix error (1 sigma ``fix_sigma_m`` per horizontal axis) - the reported position
  *jumps* by the difference at that sample (``NavSample.fix`` is True);
* dropouts: a dropout starts with rate ``dropout_per_s`` (Poisson) and lasts
  ``dropout_s``; no measurement is taken while it lasts;
* injected jumps (tests): ``jumps=((t_j, (dx, dy, dz)), ...)`` add (dx, dy, dz) to the
  reported position of every measurement taken at or after t_j (a fix that corrects a
  drift is a jump; two of opposite sign model "drift, then corrected").

phi and psi are wrapped to [-pi, pi] after the errors are added. The profile "ideal" is
the exact state at every call, without copying: ``sample(t, eta, nu).eta is eta``.

Profiles (``PROFILES``; figures are 1 sigma; ``source`` names where they come from):

* ``ideal``        - exact state, every call, no latency (today's runs).
* ``dvl-ins``      - a good DVL-aided INS at 50 Hz, 10 ms latency.
* ``surface-gnss`` - at the surface: GNSS position at 1 Hz into a MEMS AHRS, 10 Hz.
* ``degraded``     - low-grade INS, DVL near the end of its range, 5 Hz, 100 ms, dropouts.

``profile(name, **overrides)`` returns a profile with fields replaced, e.g.
``profile("ideal", rate_hz=10.0)`` is the exact state held at 10 Hz, and
``profile("dvl-ins", rate_hz=5.0, latency_s=0.05)`` the slow, late variant of the tests.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np

__all__ = ["CHANNELS", "NavProfile", "NavSample", "NavModel", "PROFILES", "profile", "profile_names"]

TWO_PI = 2.0 * math.pi
DEG = math.pi / 180.0

# channel -> indices into the 12-state (eta, nu)
CHANNELS: dict[str, tuple[int, ...]] = {
    "position": (0, 1), "depth": (2,), "attitude": (3, 4), "heading": (5,), "velocity": (6, 7, 8),
    "rates": (9, 10, 11)}
UNITS = {"position": "m", "depth": "m", "attitude": "rad", "heading": "rad", "velocity": "m/s", "rates": "rad/s"}


def _per_state(d: dict) -> np.ndarray:
    out = np.zeros(12)
    for ch, v in d.items():
        if ch not in CHANNELS:
            raise ValueError(f"unknown navigation channel {ch!r}; channels are {', '.join(CHANNELS)}")
        v = float(v)
        if not (v >= 0 and math.isfinite(v)):
            raise ValueError(f"navigation error figure for {ch} must be finite and >= 0, got {v}")
        out[list(CHANNELS[ch])] = v
    return out


@dataclass(frozen=True)
class NavProfile:
    name: str
    rate_hz: float | None = None  # None: a measurement at every call
    latency_s: float = 0.0
    white: dict = field(default_factory=dict)  # channel -> 1 sigma white noise
    bias: dict = field(default_factory=dict)  # channel -> 1 sigma Gauss-Markov bias
    bias_tau_s: float = 300.0
    drift_mps: float = 0.0  # horizontal dead-reckoning drift velocity, 1 sigma per axis
    drift_tau_s: float = 600.0
    fix_interval_s: float = 0.0  # 0: no position fixes
    fix_sigma_m: float = 0.0
    dropout_per_s: float = 0.0
    dropout_s: float = 0.0
    source: str = ""

    def __post_init__(self):
        if self.rate_hz is not None and not (self.rate_hz > 0 and math.isfinite(self.rate_hz)):
            raise ValueError(f"{self.name}: rate_hz must be > 0 (or None), got {self.rate_hz}")
        for nm in ("latency_s", "drift_mps", "fix_interval_s", "fix_sigma_m", "dropout_per_s", "dropout_s"):
            v = getattr(self, nm)
            if not (v >= 0 and math.isfinite(v)):
                raise ValueError(f"{self.name}: {nm} must be finite and >= 0, got {v}")
        for nm in ("bias_tau_s", "drift_tau_s"):
            if not getattr(self, nm) > 0:
                raise ValueError(f"{self.name}: {nm} must be > 0")
        _per_state(self.white), _per_state(self.bias)

    @property
    def is_ideal(self) -> bool:
        """Exact state at every call: no error of any kind, no latency, no rate limit."""
        return (self.rate_hz is None and self.latency_s == 0 and not any(self.white.values())
                and not any(self.bias.values()) and self.drift_mps == 0 and self.fix_sigma_m == 0
                and self.dropout_per_s == 0)

    @property
    def period_s(self) -> float | None:
        return None if self.rate_hz is None else 1.0 / self.rate_hz

    def sigma(self, kind: str = "white") -> np.ndarray:
        """Per-state 1-sigma figures (12,) of ``white`` or ``bias``."""
        return _per_state(self.white if kind == "white" else self.bias)


PROFILES: dict[str, NavProfile] = {p.name: p for p in (
    NavProfile("ideal", source="the simulator's exact state (today's runs)"),
    NavProfile(
        "dvl-ins", rate_hz=50.0, latency_s=0.01,
        white={"position": 0.02, "depth": 0.01, "attitude": 0.05 * DEG, "heading": 0.1 * DEG, "velocity": 0.003,
               "rates": 0.01 * DEG},
        bias={"depth": 0.02, "attitude": 0.01 * DEG, "heading": 0.05 * DEG, "velocity": 0.001, "rates": 0.001 * DEG},
        bias_tau_s=300.0, drift_mps=0.0005, drift_tau_s=600.0, fix_interval_s=60.0, fix_sigma_m=0.1,
        source="white noise: issue 10's 'good DVL-aided INS' figures; biases and drift from the class of FOG "
               "INS + DVL data sheets (iXblue PHINS, Sonardyne SPRINT-Nav, Kearfott SEANav: roll/pitch 0.01 deg, "
               "heading 0.02-0.05 deg, DVL-aided drift ~0.1 % of distance travelled = 0.5 mm/s at 0.5 m/s); DVL "
               "long-term accuracy ~0.2 % +- 1 mm/s (Teledyne Pathfinder, Nortek DVL500); depth 0.01 % FS pressure "
               "sensor (Keller 33X class, 200 m FS: 0.02 m); USBL/acoustic fix every 60 s at 0.1 m (short range, "
               "Sonardyne Mini-Ranger 2 / EvoLogics S2C class); output 50 Hz, 10 ms latency (INS output delay)"),
    NavProfile(
        "surface-gnss", rate_hz=10.0, latency_s=0.05,
        white={"position": 0.05, "depth": 0.02, "attitude": 0.2 * DEG, "heading": 0.5 * DEG, "velocity": 0.02,
               "rates": 0.05 * DEG},
        bias={"depth": 0.05, "attitude": 0.1 * DEG, "heading": 1.0 * DEG, "velocity": 0.01, "rates": 0.02 * DEG},
        bias_tau_s=120.0, drift_mps=0.02, drift_tau_s=60.0, fix_interval_s=1.0, fix_sigma_m=1.0,
        source="single-frequency GNSS with SBAS: ~1 m per axis, 1 Hz fixes (u-blox M8/M9 class data sheets, "
               "CEP 1.5-2.5 m) into a MEMS AHRS (Xsens MTi-600 / VectorNav VN-100 class: roll/pitch 0.2 deg, "
               "magnetic heading 0.5-1 deg, gyro noise 0.05 deg/s, bias instability ~0.02 deg/s); GNSS Doppler "
               "velocity 0.02 m/s; output 10 Hz with 50 ms latency"),
    NavProfile(
        "degraded", rate_hz=5.0, latency_s=0.1,
        white={"position": 0.1, "depth": 0.05, "attitude": 0.2 * DEG, "heading": 0.5 * DEG, "velocity": 0.01,
               "rates": 0.05 * DEG},
        bias={"depth": 0.1, "attitude": 0.1 * DEG, "heading": 0.5 * DEG, "velocity": 0.005, "rates": 0.01 * DEG},
        bias_tau_s=120.0, drift_mps=0.005, drift_tau_s=300.0, fix_interval_s=120.0, fix_sigma_m=1.0,
        dropout_per_s=0.01, dropout_s=2.0,
        source="MEMS-grade INS with a DVL near the end of its bottom-lock range: velocity 1 cm/s noise, 0.5 cm/s "
               "bias (~1 % of distance travelled drift), acoustic fixes every 120 s at 1 m (long range USBL), "
               "5 Hz output, 100 ms latency, 2 s dropouts about every 100 s (lost bottom lock); assumed, no data sheet"),
)}


def profile_names() -> list[str]:
    return list(PROFILES)


def profile(name: str | NavProfile, **overrides) -> NavProfile:
    """A named profile (or a profile object) with fields replaced."""
    if isinstance(name, NavProfile):
        p = name
    else:
        try:
            p = PROFILES[name]
        except KeyError:
            raise ValueError(f"unknown navigation profile {name!r}; choose one of {', '.join(PROFILES)}") from None
    return replace(p, **overrides) if overrides else p


@dataclass(frozen=True)
class NavSample:
    t: float  # time the measurement refers to (s)
    eta: object  # (6,) x, y, z, phi, theta, psi as reported
    nu: object  # (6,) u, v, w, p, q, r as reported
    fix: bool = False  # a position fix (or an injected jump) changed the position error at this sample
    received: float | None = None  # time of the call that delivered it


class NavModel:
    """The navigation system of one vehicle (see the module docstring)."""

    def __init__(self, prof: str | NavProfile = "ideal", seed: int = 0, jumps=()):
        self.profile = p = profile(prof)
        self.seed = int(seed)
        self.jumps = tuple(sorted((float(tj), np.asarray(d, float).reshape(3)) for tj, d in jumps))
        self._ideal = p.is_ideal and not self.jumps
        self._rng = np.random.default_rng(self.seed)
        self._white = p.sigma("white")
        self._bias_sigma = p.sigma("bias")
        self._bias = self._bias_sigma * self._rng.standard_normal(12)  # stationary start
        self._drift_v = p.drift_mps * self._rng.standard_normal(2)
        self._drift = np.zeros(2)  # accumulated horizontal dead-reckoning error since the last fix
        if p.fix_sigma_m > 0:
            self._drift = p.fix_sigma_m * self._rng.standard_normal(2)
        self._next_due: float | None = None
        self._next_fix: float | None = None
        self._t_last: float | None = None
        self._dropout_until = -math.inf
        self._pending: deque = deque()
        self._t_last_meas: float | None = None
        self.taken = self.delivered = self.dropped = self.fixes = 0

    def _advance_errors(self, dt: float) -> None:
        p, rng = self.profile, self._rng
        if dt <= 0:
            return
        if self._bias_sigma.any():
            a = math.exp(-dt / p.bias_tau_s)
            self._bias = a * self._bias + self._bias_sigma * math.sqrt(1.0 - a * a) * rng.standard_normal(12)
        if p.drift_mps > 0:
            self._drift += self._drift_v * dt
            a = math.exp(-dt / p.drift_tau_s)
            self._drift_v = a * self._drift_v + p.drift_mps * math.sqrt(1.0 - a * a) * rng.standard_normal(2)

    def _measure(self, t: float, eta, nu) -> NavSample:
        p, rng = self.profile, self._rng
        fix = False
        if p.fix_interval_s > 0:
            if self._next_fix is None:
                self._next_fix = t + p.fix_interval_s
            elif t >= self._next_fix - 1e-9:
                self._drift = p.fix_sigma_m * rng.standard_normal(2)
                self._next_fix += p.fix_interval_s * max(1, math.floor((t - self._next_fix) / p.fix_interval_s + 1e-9) + 1)
                fix = True
                self.fixes += 1
        x = np.concatenate([np.asarray(eta, float), np.asarray(nu, float)])
        err = self._bias + self._white * rng.standard_normal(12)
        err[0:2] += self._drift
        for tj, d in self.jumps:
            if tj <= t + 1e-12:
                err[0:3] += d
                if self._t_last_meas is not None and self._t_last_meas < tj - 1e-12:
                    fix = True
        self._t_last_meas = t
        x += err
        x[3] = math.remainder(x[3], TWO_PI)
        x[5] = math.remainder(x[5], TWO_PI)
        self.taken += 1
        return NavSample(t, x[:6], x[6:], fix)

    def sample(self, t: float, eta, nu) -> NavSample | None:
        t = float(t)
        if self._ideal:
            self.taken += 1
            self.delivered += 1
            return NavSample(t, eta, nu, False, t)
        p = self.profile
        if self._t_last is not None:
            if t < self._t_last:
                raise ValueError(f"navigation sample times must not decrease ({t} < {self._t_last})")
            self._advance_errors(t - self._t_last)
        self._t_last = t
        due = self._next_due is None or t >= self._next_due - 1e-9
        if due:
            per = p.period_s
            if per is not None:
                self._next_due = t + per if self._next_due is None else self._next_due + per
                if self._next_due <= t:  # called slower than the output rate: resynchronise
                    self._next_due = t + per
            if p.dropout_per_s > 0 and t >= self._dropout_until:
                dt = per if per is not None else 0.0
                if self._rng.random() < 1.0 - math.exp(-p.dropout_per_s * dt):
                    self._dropout_until = t + p.dropout_s
            if t >= self._dropout_until:
                self._pending.append((t + p.latency_s, self._measure(t, eta, nu)))
        out = None
        while self._pending and self._pending[0][0] <= t + 1e-9:
            if out is not None:
                self.dropped += 1
            out = self._pending.popleft()[1]
        if out is not None:
            self.delivered += 1
            out = replace(out, received=t)
        return out

    def shift(self, d) -> None:
        """The local frame's origin moved by -d (the vehicle now at eta[:3] + d): samples measured
        but not yet delivered move with it, so the frame change shows as no jump."""
        d = np.asarray(d, float)
        self._pending = deque((due, replace(s, eta=np.concatenate([np.asarray(s.eta[:3]) + d, s.eta[3:]])))
                              for due, s in self._pending)

    # -- stated accuracy ----------------------------------------------------
    def error_bound(self, n_sigma: float = 5.0) -> np.ndarray:
        """Per-state bound (12,) on |reported - exact| for any sample: n_sigma times the white
        and bias figures, plus, horizontally, the worst drift between fixes (n_sigma drift
        velocity over one fix interval, or the bias correlation time without fixes), plus the
        fix error and the injected jumps."""
        p = self.profile
        b = n_sigma * (self._white + self._bias_sigma)
        span = p.fix_interval_s if p.fix_interval_s > 0 else p.drift_tau_s
        b[0:2] += n_sigma * (p.drift_mps * span + p.fix_sigma_m)
        for _, d in self.jumps:
            b[0:3] += np.abs(d)
        return b
