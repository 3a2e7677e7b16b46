//! One PID loop in ideal form, as COLA2 uses it.
//!
//! `u = kp * e + I + D + feedforward`, saturated to `[-limit, limit]`, with
//! - `I` the integral term in output units, `dI/dt = (kp / ti) * e + (u_sat - u) / tt`
//!   (back-calculation anti-windup: while the output saturates, the integral is pulled back
//!   towards the value that just reaches the limit), and clamped to `±integral_limit`;
//! - `D = -kp * td * d(measurement)/dt` (derivative on the measurement, so a setpoint step
//!   gives no derivative kick), the rate either measured (a velocity for a position loop) or
//!   differentiated numerically through a first-order filter of time constant `td / n`.

use crate::config::PidGains;

/// State of one PID loop.
#[derive(Debug, Clone, PartialEq)]
pub struct Pid {
    gains: PidGains,
    /// Output saturation (>= 0).
    limit: f64,
    integral: f64,
    last_measurement: Option<f64>,
    filtered_rate: f64,
    /// Output of the last update (after the PID's own saturation).
    last_output: f64,
}

impl Pid {
    /// A PID with output saturated to `[-limit, limit]`.
    pub fn new(gains: PidGains, limit: f64) -> Self {
        Self {
            gains,
            limit: limit.abs(),
            integral: 0.0,
            last_measurement: None,
            filtered_rate: 0.0,
            last_output: 0.0,
        }
    }

    pub fn gains(&self) -> &PidGains {
        &self.gains
    }

    /// Integral term, output units.
    pub fn integral(&self) -> f64 {
        self.integral
    }

    /// Forgets the integral and the derivative history.
    pub fn reset(&mut self) {
        self.integral = 0.0;
        self.last_measurement = None;
        self.filtered_rate = 0.0;
        self.last_output = 0.0;
    }

    /// Back-calculation against a saturation downstream of the PID: the actuators delivered
    /// `achieved` (output units) of the last output. The integral is pulled towards the value
    /// that would have produced it, at the same tracking rate as the PID's own saturation
    /// (`dt / tracking_time`), so it does not wind up while e.g. the thruster allocation serves
    /// a higher-priority DOF. No effect when `achieved` equals the last output or without
    /// an integral.
    pub fn track_achieved(&mut self, achieved: f64, dt_s: f64) {
        let g = self.gains;
        if !(dt_s > 0.0 && g.ti_s > 0.0 && achieved.is_finite()) {
            return;
        }
        let tt = if g.tracking_time_s > 0.0 {
            g.tracking_time_s
        } else {
            g.ti_s
        };
        let excess = achieved - self.last_output;
        // Never more than the excess itself (a tracking time shorter than dt would overshoot).
        self.integral += excess * (dt_s / tt).min(1.0);
        self.integral = self.integral.clamp(-g.integral_limit, g.integral_limit);
        self.last_output = achieved;
    }

    /// One update with error `error = setpoint - measurement`, returning the saturated output.
    ///
    /// `measurement_rate` is d(measurement)/dt when it is measured directly; `None` to
    /// differentiate `measurement` numerically. `dt_s <= 0` evaluates the law without
    /// advancing the integral or the derivative filter.
    pub fn update(
        &mut self,
        error: f64,
        measurement: f64,
        measurement_rate: Option<f64>,
        feedforward: f64,
        dt_s: f64,
    ) -> f64 {
        let g = self.gains;
        let rate = match measurement_rate {
            Some(r) => r,
            None => {
                if dt_s > 0.0 {
                    if let Some(prev) = self.last_measurement {
                        let raw = (measurement - prev) / dt_s;
                        let tf = if g.derivative_filter_n > 0.0 {
                            g.td_s / g.derivative_filter_n
                        } else {
                            0.0
                        };
                        let alpha = dt_s / (tf + dt_s);
                        self.filtered_rate += alpha * (raw - self.filtered_rate);
                    }
                    self.last_measurement = Some(measurement);
                }
                self.filtered_rate
            }
        };
        let d = -g.kp * g.td_s * rate;
        let raw = g.kp * error + self.integral + d + feedforward;
        let out = raw.clamp(-self.limit, self.limit);
        if dt_s > 0.0 && g.ti_s > 0.0 {
            let tt = if g.tracking_time_s > 0.0 {
                g.tracking_time_s
            } else {
                g.ti_s
            };
            self.integral += dt_s * (g.kp / g.ti_s * error + (out - raw) / tt);
            self.integral = self.integral.clamp(-g.integral_limit, g.integral_limit);
        }
        self.last_output = out;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pi() -> Pid {
        Pid::new(
            PidGains {
                kp: 2.0,
                ti_s: 1.0,
                integral_limit: 10.0,
                ..PidGains::default()
            },
            1.0,
        )
    }

    #[test]
    fn proportional_and_saturation() {
        let mut p = Pid::new(PidGains::p(2.0), 1.0);
        assert_eq!(p.update(0.25, 0.0, None, 0.0, 0.01), 0.5);
        assert_eq!(p.update(3.0, 0.0, None, 0.0, 0.01), 1.0);
        assert_eq!(p.update(-3.0, 0.0, None, 0.0, 0.01), -1.0);
        assert_eq!(p.update(0.1, 0.0, None, 0.2, 0.01), 0.4); // feed-forward adds
    }

    #[test]
    fn integral_removes_a_constant_error_rate() {
        let mut p = pi();
        // Small error, unsaturated: I grows at kp/ti * e.
        for _ in 0..100 {
            p.update(0.1, 0.0, None, 0.0, 0.01);
        }
        assert!((p.integral() - 0.2).abs() < 1e-9, "{}", p.integral());
    }

    #[test]
    fn back_calculation_stops_windup() {
        // A saturated output with a large error for 10 s.
        let mut with = pi();
        for _ in 0..1000 {
            with.update(5.0, 0.0, None, 0.0, 0.01);
        }
        // Without back-calculation the integral would reach the clamp (10); with it, it settles
        // where kp/ti*e = (raw - out)/tt, i.e. I = e*kp*tt/ti - kp*e + out = 10 - 10 + 1 = 1.
        assert!(
            with.integral() < 1.5,
            "integral wound up: {}",
            with.integral()
        );
        // Reversing the error: the output leaves saturation at once (no windup to unwind).
        let out = with.update(-0.2, 0.0, None, 0.0, 0.01);
        assert!(out < 1.0, "still saturated after the error reversed: {out}");

        // Integral clamp alone (no saturation reached because the limit is large).
        let mut clamp = Pid::new(
            PidGains {
                kp: 1.0,
                ti_s: 0.1,
                integral_limit: 0.3,
                ..PidGains::default()
            },
            100.0,
        );
        for _ in 0..1000 {
            clamp.update(1.0, 0.0, None, 0.0, 0.01);
        }
        assert_eq!(clamp.integral(), 0.3);
    }

    #[test]
    fn a_downstream_saturation_stops_windup_too() {
        // The PID asks for 0.5 and more (its own limit is far) but the actuators deliver
        // nothing, for 10 s.
        let wide = || {
            Pid::new(
                PidGains {
                    kp: 2.0,
                    ti_s: 1.0,
                    integral_limit: 10.0,
                    ..PidGains::default()
                },
                100.0,
            )
        };
        let mut free = wide();
        let mut tracked = wide();
        for _ in 0..1000 {
            free.update(0.25, 0.0, None, 0.0, 0.01);
            tracked.update(0.25, 0.0, None, 0.0, 0.01);
            tracked.track_achieved(0.0, 0.01);
        }
        assert!(free.integral() > 4.9, "{}", free.integral());
        // With tracking the integral settles where kp/ti e = (raw - achieved)/tt: small.
        assert!(tracked.integral() < 0.1, "{}", tracked.integral());
        // Delivered in full: tracking changes nothing.
        let mut a = pi();
        let mut b = pi();
        for _ in 0..100 {
            let out = a.update(0.1, 0.0, None, 0.0, 0.01);
            b.update(0.1, 0.0, None, 0.0, 0.01);
            b.track_achieved(out, 0.01);
        }
        assert_eq!(a.integral(), b.integral());
    }

    #[test]
    fn derivative_acts_on_the_measurement_only() {
        let mut p = Pid::new(
            PidGains {
                kp: 1.0,
                td_s: 0.5,
                ..PidGains::default()
            },
            100.0,
        );
        // Setpoint step (error jumps) with a still measurement: no kick beyond kp*e.
        p.update(0.0, 1.0, None, 0.0, 0.01);
        assert_eq!(p.update(1.0, 1.0, None, 0.0, 0.01), 1.0);
        // A measured rate opposes the motion: -kp*td*rate.
        assert_eq!(p.update(0.0, 0.0, Some(0.4), 0.0, 0.01), -0.2);
        // Numerical derivative of a ramp converges to the ramp slope.
        let mut q = Pid::new(
            PidGains {
                kp: 1.0,
                td_s: 0.5,
                ..PidGains::default()
            },
            100.0,
        );
        let mut out = 0.0;
        for k in 0..500 {
            out = q.update(0.0, 0.3 * k as f64 * 0.01, None, 0.0, 0.01);
        }
        assert!((out + 0.15).abs() < 1e-6, "{out}");
    }
}
