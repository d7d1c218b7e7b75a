//! The `--truth-out` CSV the tests judge the flights against.

use std::io::Write;
use std::path::PathBuf;

use crate::world::World;

/// The `--truth-out` CSV: every vehicle's true position at 10 Hz, flushed per row.
pub(super) struct TruthCsv {
    path: PathBuf,
    out: std::io::BufWriter<std::fs::File>,
    next_s: f64,
    /// Whether a write failed already (said once in the log).
    failed: bool,
}

impl TruthCsv {
    pub(super) fn create(path: &std::path::Path) -> Option<Self> {
        match std::fs::File::create(path) {
            Ok(file) => {
                let mut csv = Self {
                    path: path.to_path_buf(),
                    out: std::io::BufWriter::new(file),
                    next_s: 0.0,
                    failed: false,
                };
                let written = writeln!(csv.out, "t_s,vehicle,n_m,e_m,d_m");
                let flushed = csv.out.flush();
                csv.check(written.and(flushed));
                Some(csv)
            }
            Err(e) => {
                tracing::warn!(path = %path.display(), error = %e, "cannot write the truth CSV");
                None
            }
        }
    }

    /// Writes the rows due at `now` (s).
    pub(super) fn record(&mut self, now: f64, world: &World) {
        if now < self.next_s {
            return;
        }
        self.next_s += 0.1;
        let mut written = Ok(());
        for i in 0..world.vehicle_count() {
            if let Some(v) = world.vehicle(i) {
                let p = v.true_position_m();
                written = written.and(writeln!(
                    self.out,
                    "{now:.3},{},{},{},{}",
                    i + 1,
                    p.x,
                    p.y,
                    p.z
                ));
            }
        }
        let flushed = self.out.flush();
        self.check(written.and(flushed));
    }

    /// The ground truth tests judge against has a gap: said once, the simulation goes on.
    fn check(&mut self, written: std::io::Result<()>) {
        if let Err(e) = written
            && !std::mem::replace(&mut self.failed, true)
        {
            tracing::warn!(
                path = %self.path.display(),
                error = %e,
                "cannot write the truth CSV; rows are missing"
            );
        }
    }
}
