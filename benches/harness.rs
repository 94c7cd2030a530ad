//! A minimal, dependency-free benchmark harness shared by the `cargo bench`
//! targets of ifprs: it runs a closure repeatedly, reports the median and the
//! spread of the wall times, and appends rows to a Markdown table.
//!
//! Timings on shared machines are noisy: always compare two variants in the
//! same run and quote ratios of medians.

use std::time::Instant;

/// Result of timing one case.
#[derive(Clone, Debug)]
pub struct Timing {
    /// Median wall time of one repetition [s].
    pub median_s: f64,
    /// Fastest repetition [s].
    pub min_s: f64,
    /// Slowest repetition [s].
    pub max_s: f64,
    /// Number of timed repetitions.
    pub reps: usize,
}

/// Times `f` `reps` times after `warmup` untimed calls.
pub fn time<F: FnMut()>(warmup: usize, reps: usize, mut f: F) -> Timing {
    for _ in 0..warmup {
        f();
    }
    let mut ts: Vec<f64> = (0..reps.max(1))
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed().as_secs_f64()
        })
        .collect();
    ts.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let n = ts.len();
    let median_s = if n % 2 == 1 { ts[n / 2] } else { 0.5 * (ts[n / 2 - 1] + ts[n / 2]) };
    Timing { median_s, min_s: ts[0], max_s: ts[n - 1], reps: n }
}

/// Number of rayon threads in use.
pub fn threads() -> usize {
    rayon::current_num_threads()
}
