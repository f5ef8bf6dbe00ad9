//! Six `joint-sim` interpreters on one bus, for the master's tests: frames
//! go to every joint; each tick runs every joint with perfect tracking.

use joint_sim::{Config, Feedback, Interpreter, Tick};
use mdlg_wire::FdFrame;

/// The joints.
pub struct Drives(pub Vec<Interpreter<64>>);

impl Drives {
    /// `n` joints, indices 0 ..
    pub fn new(n: usize) -> Self {
        Self(
            (0..n)
                .map(|j| {
                    Interpreter::new(Config {
                        joint: j as u8,
                        ..Config::default()
                    })
                })
                .collect(),
        )
    }

    /// Hands `f`, arrived at `at`, to every joint (a refused frame changes
    /// nothing in the joint).
    pub fn deliver(&mut self, at: u64, f: &FdFrame) {
        for j in &mut self.0 {
            let _ = j.on_frame(f, at);
        }
    }

    /// One servo tick of every joint at `now`, each tracking its reference
    /// exactly; `seen` gets each joint's index, the joint and its tick.
    /// Returns the status frames due.
    pub fn tick(
        &mut self,
        now: u64,
        mut seen: impl FnMut(usize, &Interpreter<64>, &Tick),
    ) -> Vec<FdFrame> {
        let mut out = Vec::new();
        for (i, j) in self.0.iter_mut().enumerate() {
            let fb = Feedback {
                position: j.reference().p,
                ..Feedback::default()
            };
            let tick = j.tick(now, Some(fb));
            seen(i, j, &tick);
            out.extend(tick.status);
        }
        out
    }
}
