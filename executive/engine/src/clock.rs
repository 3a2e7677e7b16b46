//! Engine time. The engine never reads the wall clock: the caller ticks the tree with the
//! time of its clock (the bus's lockstep clock in simulation, a monotonic clock on the
//! vehicle, a manual clock in tests).

use std::cell::Cell;

/// A source of engine time in seconds. Must not go backwards.
pub trait Clock {
    fn now_s(&self) -> f64;
}

/// A clock moved by hand (tests, faster-than-real-time runs).
#[derive(Debug, Default)]
pub struct ManualClock {
    t: Cell<f64>,
}

impl ManualClock {
    pub fn new(start_s: f64) -> Self {
        ManualClock {
            t: Cell::new(start_s),
        }
    }
    pub fn set(&self, t_s: f64) {
        self.t.set(t_s);
    }
    pub fn advance(&self, dt_s: f64) {
        self.t.set(self.t.get() + dt_s);
    }
}

impl Clock for ManualClock {
    fn now_s(&self) -> f64 {
        self.t.get()
    }
}

impl<F: Fn() -> f64> Clock for F {
    fn now_s(&self) -> f64 {
        self()
    }
}
