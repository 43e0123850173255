"""State estimator between the navigation system and the control law.

The backstepping law differentiates its error coordinates analytically: it needs a state
that is consistent in time (position, attitude, velocity and rates of the *same* instant),
current at the control tick, and smooth at the bandwidth of the loop. A navigation system
delivers none of that by itself: samples at 5-50 Hz, each ``latency`` old, with noise, bias
and position-fix jumps (``vehicle_sim.navigation``).

``StateEstimator(rhs, config).update(t, sample) -> (eta, nu) | None`` is called at every
control tick with the navigation sample delivered at that tick (or None), and
``command(t, tau)`` with the tau the law then applies from t on (zero-order hold).

Kinds (``EstimatorConfig.kind``):

* ``"exact"``: pass the sample through untouched (the same objects). For the "ideal"
  profile, whose sample is the exact state at every tick: today's runs bit for bit.
* ``"hold"``: the latest sample as it is, held between samples (what a law run directly
  on navigation output sees; the baseline of the comparison).
* ``"predictor"`` (default for every non-ideal profile): a fixed-gain observer on the
  vehicle model, with latency compensation:

  1. Anchor. The estimate x_a at the stamp t_a of the last sample used, and the estimated
     disturbance accelerations d (6, body frame).
  2. Correction. A sample z stamped t_m > t_a: propagate x_a from t_a to t_m with the model
     under the logged tau (the ZOH pieces the law actually applied) plus d, giving x^-.
     Then, with dt = t_m - t_a and the innovation e = z - x^- (angles wrapped):
       position:  x += clip(K_p e, v_corr dt),  K_p = 1 - exp(-dt / T_position);
                  the clip bounds the rate at which the position estimate may move:
                  a position-fix jump becomes a ramp at ``v_correction`` (then an
                  exponential tail), never a step the law differentiates;
       attitude:  x += K_a e, K_a = 1 - exp(-dt / T_attitude) (a complementary filter:
                  between corrections the angles follow the integrated rates);
       velocity:  x += 2 w_v dt e, d += w_v^2 dt e (second-order observer, double pole at
                  -w_v: the disturbance estimate removes the steady lag an unmodelled
                  force would otherwise cause), with e = z_v - b_v - x_v: the measured
                  body velocity less its estimated bias b_v;
       velocity bias: b_v -= dt / (T_position T_velocity_bias) J1^T e_position (the integral
                  of the position innovation in the body frame: a velocity the position
                  measurements do not confirm is a bias of the velocity measurement);
       rates:     the same with w_r.
     Both bandwidths are capped at w_dt_max / dt (0.5 / dt): the per-sample update
     (v, d) <- (v + 2 w dt e, d + w^2 dt e) is the Euler discretisation of the observer,
     stable only for small w dt (w_r = 20 rad/s at 10 Hz, w dt = 2, diverges in 4 s).
     The corrected state becomes the new anchor.
  3. Prediction. Propagate the anchor to the control tick t (RK4 per ZOH piece), which
     compensates the latency: the law sees x(t), not x(t - latency).
  Between samples the last prediction is advanced tick by tick.

Position-fix jumps: shift the reference consistently. The virtual target waits only
d_e ~ delta (0.2 m) ahead of the vehicle, so the law cannot absorb a position estimate
that moves by more than a fraction of delta faster than its own (10 s) guidance: moved
forward the target falls behind (a_1 < 0); moved sideways the target's bearing turns by
shift/d_e while the law's feedforward (computed from e_dot = p_d' sigma_dot - J1 v, i.e.
from the velocity, not from the moving estimate) sees nothing. Measured on U-ON at
50 Hz: a fix of 0.14 m blended at 0.1 m/s, and a 1 m fix blended at 0.1 m/s, both fault
within 8 s (a_1/d_e < 0). So a jump is not blended into the state at all:

* a sample flagged ``fix`` (the navigation system's reset, cf. MAVLink ODOMETRY
  reset_counter) or an innovation above ``jump_gate_m`` snaps the position estimate to
  the measurement, and the jump is handed to the caller (``pop_jump``);
* the caller moves the reference with it (``OffsetReference.absorb``): sigma by the
  along-track part (the target keeps its place relative to the vehicle), and the path by
  the cross-track part as an offset that returns to zero along the path with a C2
  (quintic smoothstep) blend over ``blend_per_m`` x |offset| metres (at least
  ``blend_min_m``). p_d - eta_1 is continuous, the law sees a smooth path from where
  the vehicle now knows it is back onto the mission path, with p_d', p_d'' including the
  blend, so its feedforward is consistent. Slope of the blend <= 1.875 / blend_per_m
  (0.19 for 10: an 11 deg approach).

Fix streams are fused, not snapped. Fixes at most ``fix_stream_s`` (10 s: less than one
reference blend lasts) apart, e.g. 1 Hz GNSS at 1 m, are a position sensor, not resets:
snapping each and shifting the reference by 1 m every second faulted surface-gnss within
44 s. While they stream, every horizontal innovation (fix or not, no gate) goes through the
filter with T_fix = 120 s and the velocity bias with T_fix_bias = 60 s (zeta 0.35): for 1 m
fixes at 1 Hz the linear loop leaves ~0.11 m of position noise and 1 mm/s of velocity-bias
noise, and the correction the law cannot see in the velocity (K e) stays below the clip.
The law sees a smooth dead-reckoned position; its absolute error is then the navigation's
(surface-gnss, U-ON: < 1.3 m horizontally, within the profile's 5-sigma bound). Depth keeps
its own constants. When no fix has come for fix_stream_s the stream has ended and fixes
are snapped again.

Smaller innovations go through the filter above, the position correction clipped at
``v_correction`` per second; their along-track part moves sigma too (``position_correction``,
``shift_sigma``).

Model: ``rhs`` is the derivative of the 12-state f(*x, *tau) -> 12-tuple, e.g. the
vehicle_sim kernel of the preset (``StateEstimator.for_vehicle``). No disturbance, no
current: what the model misses ends in d.

Velocity bias. A DVL's bias (1 mm/s for dvl-ins) is invisible to the velocity observer, but
the law sees it: e_dot = p_d' sigma_dot - J1 v enters the desired angle rates divided by
d_e, and the angle loop (K2 ~ 0.1 1/s) turns a rate error b/d_e into a steady angle error
b/(d_e K2): 1 mm/s -> 0.05 rad. The vehicle then flies with its body axis 3 deg off the
line of sight, a_1/d_e < 1, sigma falls behind (waiting law) and the position corrections
move it back further. Measured on U-ON at 50 Hz (dvl-ins, 1310 s): gamma_1 mean -0.059
rad, mean 1 - a_1/d_e = 0.0037, sigma 0.47 behind the exact run at the end, which arrives
later, in the final u0 taper at another phase of the disturbance: d_e peaks there at 0.280
(5 Hz: 0.299). The position measurements see the bias (the dead-reckoned estimate drifts
away from them at b), so the position loop gets an integral term: with K = 1/T_position
and k_b = 1/(T_position T_velocity_bias) the position/bias error obeys s^2 + K s + k_b,
poles -0.036 and -0.46 1/s for the defaults (2 s, 30 s): the bias is learnt in ~28 s, and
white position noise (0.02 m at 50 Hz) leaves 0.05 mm/s rms in it. With it: gamma_1 mean
-0.004 rad, d_e max 0.269 (50 Hz) and 0.272 m (5 Hz, 50 ms). What the estimate then still
misses is the navigation's own position drift rate (0.5 mm/s for dvl-ins), which the
position measurements share.

Parameters (defaults; they set the bandwidth the loop needs, derived in the README):
T_position 2 s, v_correction 0.02 m/s, T_velocity_bias 30 s, T_attitude 2 s, w_velocity 1 rad/s, w_rates
20 rad/s. The path-following guidance is slow (k1 = K2 = 0.1 1/s: 10 s), so a 2 s filter
on position and angles costs little phase; the rate loops are fast (k_eff/m up to 1/h), so
rates are filtered lightly. The dominant noise path is velocity: e_dot = p_d' sigma_dot -
J1 v enters the desired rates divided by d_e ~ 0.2 m and is multiplied by k_eff ~ m/h;
w_velocity = 1 rad/s cuts 3 mm/s of white velocity noise at 50 Hz by a factor ~8.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Callable

from .kinematics import rotation, wrap
from .reference import DerivedReference

__all__ = ["EstimatorConfig", "StateEstimator", "KINDS", "shift_sigma", "OffsetReference"]

KINDS = ("exact", "hold", "predictor")


@dataclass(frozen=True)
class EstimatorConfig:
    kind: str = "predictor"
    T_position: float = 2.0  # s
    v_correction: float = 0.02  # m/s, the fastest a filtered correction moves the position estimate
    jump_gate_m: float = 0.5  # an unflagged position innovation above this is a jump
    blend_per_m: float = 10.0  # path length of the reference blend per metre of cross-track jump
    blend_min_m: float = 5.0
    T_attitude: float = 2.0  # s
    w_velocity: float = 1.0  # rad/s
    w_rates: float = 20.0  # rad/s
    disturbance: bool = True  # estimate d (the integral part of the velocity/rate observers)
    w_dt_max: float = 0.5  # observer bandwidths are capped at w_dt_max / (sample interval)
    T_velocity_bias: float = 30.0  # s, slow pole of the position loop that estimates the velocity bias (inf: off)
    fix_stream_s: float = 10.0  # fixes at most this far apart are a stream (e.g. GNSS): fused, not snapped
    T_fix: float = 120.0  # s, position time constant while fixes stream in
    T_fix_bias: float = 60.0  # s, velocity-bias time constant while fixes stream in

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"unknown estimator kind {self.kind!r}; choose one of {', '.join(KINDS)}")
        for nm in ("T_position", "v_correction", "T_attitude", "w_velocity", "w_rates", "jump_gate_m", "blend_per_m",
                   "blend_min_m", "T_velocity_bias", "fix_stream_s", "T_fix", "T_fix_bias"):
            if not getattr(self, nm) > 0:
                raise ValueError(f"estimator {nm} must be > 0")




def shift_sigma(ref, sigma: float, delta) -> float:
    """sigma moved so that p_d follows the along-track part of a position shift delta.

    The first-order step (delta . p_d') / |p_d'|^2 is shortened (halved) until p_d moves by
    no more than |delta|: near a final path end |p_d'| -> 0 and the step alone would throw
    the target metres back along the path (measured on U-ON, exact state at 10 Hz: a 0.35 mm
    correction where |p_d'| = 0.017 m moved sigma by -1.18, the target 10 m back, and the
    run faulted at the end)."""
    p0, (tx, ty, tz), _ = ref.at(sigma)
    n2 = tx * tx + ty * ty + tz * tz
    if n2 < 1e-12:
        return sigma
    lo, hi = ref.sigma_range
    lim = math.sqrt(delta[0] * delta[0] + delta[1] * delta[1] + delta[2] * delta[2])
    ds = (delta[0] * tx + delta[1] * ty + delta[2] * tz) / n2
    for _ in range(60):
        s_new = min(max(sigma + ds, lo), hi)
        p1 = ref.at(s_new)[0]
        if math.dist(p0, p1) <= lim * (1.0 + 1e-9):
            return s_new
        ds *= 0.5
    return sigma


class OffsetReference(DerivedReference):
    """A reference path plus offsets that blend out along sigma (C2, quintic smoothstep).

    Delegates to ``base`` (``at``, ``sigma_range``, ``final``, ``end_point``); the offsets
    are o_k (1 - s((sigma - s0_k) / L_k)) with s(u) = 10u^3 - 15u^4 + 6u^5 on [0, 1].
    """

    def __init__(self, base, config: EstimatorConfig = EstimatorConfig()):
        super().__init__(base)
        self.config = config
        self.blends: list = []  # (sigma0, length in sigma, (ox, oy, oz))

    @property
    def end_point(self):
        return self.base_end

    def offset(self, sigma: float):
        ox = oy = oz = dx = dy = dz = ax = ay = az = 0.0
        for s0, ls, (cx, cy, cz) in self.blends:
            u = (sigma - s0) / ls
            if u >= 1.0:
                continue
            if u <= 0.0:
                w, w1, w2 = 1.0, 0.0, 0.0
            else:
                u2 = u * u
                w = 1.0 - u2 * u * (10.0 - 15.0 * u + 6.0 * u2)
                w1 = -30.0 * u2 * (1.0 - u) ** 2 / ls
                w2 = -60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (ls * ls)
            ox, oy, oz = ox + w * cx, oy + w * cy, oz + w * cz
            dx, dy, dz = dx + w1 * cx, dy + w1 * cy, dz + w1 * cz
            ax, ay, az = ax + w2 * cx, ay + w2 * cy, az + w2 * cz
        return (ox, oy, oz), (dx, dy, dz), (ax, ay, az)

    def at(self, sigma: float):
        p, t, a = self.base.at(sigma)
        if not self.blends:
            return p, t, a
        o, do, ddo = self.offset(sigma)
        return ((p[0] + o[0], p[1] + o[1], p[2] + o[2]), (t[0] + do[0], t[1] + do[1], t[2] + do[2]),
                (a[0] + ddo[0], a[1] + ddo[1], a[2] + ddo[2]))

    def absorb(self, sigma: float, delta) -> float:
        """The position estimate jumped by delta: returns the new sigma (along-track part) and
        adds the cross-track part as an offset blended out ahead of it."""
        self.blends = [b for b in self.blends if sigma < b[0] + b[1]]
        _, (tx, ty, tz), _ = self.base.at(sigma)
        n2 = tx * tx + ty * ty + tz * tz
        s_new = shift_sigma(self.base, sigma, delta)
        # what remains after the along-track move, measured against the current (offset) reference
        p_old = self.at(sigma)[0]
        p_new = self.at(s_new)[0]
        cross = tuple(p_old[i] + delta[i] - p_new[i] for i in range(3))
        mag = math.sqrt(sum(c * c for c in cross))
        if mag > 1e-9:
            n = math.sqrt(n2) if n2 > 1e-12 else 1.0
            length = max(self.config.blend_min_m, self.config.blend_per_m * mag) / n
            self.blends.append((s_new, length, cross))
        return s_new


class StateEstimator:
    def __init__(self, rhs: Callable | None, config: EstimatorConfig = EstimatorConfig(), max_step: float = 0.02):
        self.config = c = config
        if c.kind == "predictor" and rhs is None:
            raise ValueError("the predictor needs the vehicle model (rhs)")
        self._rhs = rhs
        self.max_step = float(max_step)
        self.ready = False
        self._last = None  # hold / exact: last sample
        self._taus: deque = deque()  # (t_start, tau tuple)
        self._ta = self._tc = 0.0
        self._xa = self._xc = None
        self._d = (0.0,) * 6
        self._bv = (0.0, 0.0, 0.0)  # estimated bias of the measured body velocity (m/s)
        self.samples = 0
        self.last_innovation = None  # (12,) of the last correction (diagnostics)
        self.position_correction = (0.0, 0.0, 0.0)  # sum of the filtered corrections applied to the position
        self._jump = None  # position jump not yet handed to the caller
        self.jumps = 0
        self._t_fix = -math.inf  # stamp of the last position fix: a stream needs two fixes fix_stream_s apart
        self.streaming = False  # position fixes arrive as a stream: fused into the dead reckoning

    @classmethod
    def for_vehicle(cls, params, config: EstimatorConfig = EstimatorConfig(), max_step: float = 0.02):
        from ..vehicle_sim.kernel import make_rhs

        return cls(make_rhs(params) if config.kind == "predictor" else None, config, max_step)

    # ------------------------------------------------------------------
    def command(self, t: float, tau) -> None:
        """tau applied from t on (until the next command)."""
        if self.config.kind != "predictor":
            return
        tau = tuple(float(v) for v in tau)
        if self._taus and t <= self._taus[-1][0] + 1e-12:
            self._taus[-1] = (self._taus[-1][0], tau)
        else:
            self._taus.append((float(t), tau))

    def update(self, t: float, sample=None):
        """The state estimate at t, given the sample delivered now (or None); None until the first sample."""
        kind = self.config.kind
        if kind == "exact":
            if sample is None:
                raise ValueError("estimator 'exact' needs a sample at every call (profile 'ideal')")
            self.ready = True
            self.samples += 1
            return sample.eta, sample.nu
        if kind == "hold":
            if sample is not None:
                self._last = sample
                self.samples += 1
                self.ready = True
            return None if self._last is None else (self._last.eta, self._last.nu)
        if sample is not None:
            self._correct(sample)
        if not self.ready:
            return None
        if t > self._tc:
            self._xc = self._propagate(self._xc, self._tc, t)
            self._tc = t
        x = self._xc
        return x[:6], x[6:]

    # ------------------------------------------------------------------
    def _correct(self, s) -> None:
        z = tuple(float(v) for v in s.eta) + tuple(float(v) for v in s.nu)
        tm = float(s.t)
        self.samples += 1
        if not self.ready:
            self._xa = self._xc = z
            self._ta = self._tc = tm
            self.ready = True
            return
        if tm <= self._ta:
            return  # older than what was used already
        c = self.config
        xp = list(self._propagate(self._xa, self._ta, tm))
        dt = tm - self._ta
        bv = self._bv
        e = [a - b for a, b in zip(z, xp)]
        e[3], e[5] = wrap(e[3]), wrap(e[5])
        e[6], e[7], e[8] = e[6] - bv[0], e[7] - bv[1], e[8] - bv[2]  # the velocity measurement less its bias
        en = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
        fix = bool(getattr(s, "fix", False))
        if fix:
            self.streaming = tm - self._t_fix <= c.fix_stream_s
            self._t_fix = tm
        elif self.streaming and tm - self._t_fix > c.fix_stream_s:
            self.streaming = False  # the stream has stopped: back to isolated fixes
        # horizontal position: the fix stream's constants while it streams; depth (its own sensor) always the normal ones
        T_h, T_hb = (c.T_fix, c.T_fix_bias) if self.streaming else (c.T_position, c.T_velocity_bias)
        if not self.streaming and (fix or en > c.jump_gate_m):
            xp[0], xp[1], xp[2] = z[0], z[1], z[2]  # snap; the caller shifts the reference
            j = self._jump or (0.0, 0.0, 0.0)
            self._jump = (j[0] + e[0], j[1] + e[1], j[2] + e[2])
            self.jumps += 1
        else:
            kh, kz = 1.0 - math.exp(-dt / T_h), 1.0 - math.exp(-dt / c.T_position)
            cx, cy, cz = kh * e[0], kh * e[1], kz * e[2]
            n = math.sqrt(cx * cx + cy * cy + cz * cz)
            lim = c.v_correction * dt
            if n > lim:
                cx, cy, cz = cx * lim / n, cy * lim / n, cz * lim / n
            xp[0] += cx
            xp[1] += cy
            xp[2] += cz
            pc = self.position_correction
            self.position_correction = (pc[0] + cx, pc[1] + cy, pc[2] + cz)
            if math.isfinite(T_hb) and math.isfinite(c.T_velocity_bias):
                # the integral of the position innovation, in the body frame: a velocity that
                # the position measurements do not confirm is a bias of the velocity measurement
                j11, j12, j13, j21, j22, j23, j31, j32, j33 = rotation(xp[3], xp[4], xp[5])
                kbh, kbz = dt / (T_h * T_hb), dt / (c.T_position * c.T_velocity_bias)
                gx, gy, gz = kbh * e[0], kbh * e[1], kbz * e[2]
                self._bv = (bv[0] - (j11 * gx + j21 * gy + j31 * gz),
                            bv[1] - (j12 * gx + j22 * gy + j32 * gz),
                            bv[2] - (j13 * gx + j23 * gy + j33 * gz))
        ka = 1.0 - math.exp(-dt / c.T_attitude)
        for i in (3, 4, 5):
            xp[i] += ka * e[i]
        xp[3], xp[5] = wrap(xp[3]), wrap(xp[5])
        d = list(self._d)
        wmax = c.w_dt_max / dt  # the discrete observer is stable with margin only for w dt small
        wv, wr = min(c.w_velocity, wmax), min(c.w_rates, wmax)
        for i, w in ((6, wv), (7, wv), (8, wv), (9, wr), (10, wr), (11, wr)):
            xp[i] += 2.0 * w * dt * e[i]
            if c.disturbance:
                d[i - 6] += w * w * dt * e[i]
        self._d = tuple(d)
        self.last_innovation = e
        self._xa, self._ta = tuple(xp), tm
        self._xc, self._tc = self._xa, tm
        while len(self._taus) > 1 and self._taus[1][0] <= tm + 1e-12:
            self._taus.popleft()

    def _propagate(self, x, t0: float, t1: float):
        """x from t0 to t1 under the logged tau (RK4 per ZOH piece, pieces <= max_step)."""
        taus = self._taus
        if t1 <= t0 + 1e-12:
            return x
        zero = (0.0,) * 6
        i = 0
        n = len(taus)
        while i + 1 < n and taus[i + 1][0] <= t0 + 1e-12:
            i += 1
        t = t0
        while t < t1 - 1e-12:
            tau = taus[i][1] if n and taus[i][0] <= t + 1e-12 else zero
            t_next = taus[i + 1][0] if i + 1 < n else math.inf
            seg_end = min(t1, t_next)
            while t < seg_end - 1e-12:
                h = min(self.max_step, seg_end - t)
                x = self._rk4(x, tau, h)
                t += h
            t = seg_end
            if t_next <= t + 1e-12:
                i += 1
        return x[:3] + (wrap(x[3]), x[4], wrap(x[5])) + x[6:]

    def _rk4(self, x, tau, h):
        rhs, d = self._rhs, self._d

        def f(y):
            k = rhs(*y, *tau)
            return k[:6] + (k[6] + d[0], k[7] + d[1], k[8] + d[2], k[9] + d[3], k[10] + d[4], k[11] + d[5])

        hh = 0.5 * h
        k1 = f(x)
        k2 = f(tuple(a + hh * b for a, b in zip(x, k1)))
        k3 = f(tuple(a + hh * b for a, b in zip(x, k2)))
        k4 = f(tuple(a + h * b for a, b in zip(x, k3)))
        h6 = h / 6.0
        return tuple(a + h6 * (b1 + 2.0 * (b2 + b3) + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4))

    def pop_jump(self):
        """The position jump (3,) applied since the last call, or None."""
        j, self._jump = self._jump, None
        return j

    @property
    def disturbance(self) -> tuple:
        """Estimated disturbance accelerations (body frame, m/s^2 and rad/s^2)."""
        return self._d

    @property
    def velocity_bias(self) -> tuple:
        """Estimated bias of the measured body velocity (m/s), subtracted from the velocity measurements."""
        return self._bv
