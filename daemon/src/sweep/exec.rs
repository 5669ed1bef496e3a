//! Runs a sweep's points in parallel: `jobs` scoped threads pull the next run's index from one
//! atomic counter, each run is [`crate::sim::run`] judged into an [`Outcome`], and the results
//! are put back in the points' order, so the outcome does not depend on `jobs`. Progress goes
//! to the log (stderr) about every 10 % of the runs, with the time left.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use super::outcome::{Outcome, Status, Works};
use super::spec::Point;

/// The default number of parallel runs: the cores this process may use.
pub fn default_jobs() -> usize {
    std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
}

/// Runs one point.
pub fn run_point(point: &Point, works: &Works) -> Outcome {
    let file = match &point.file {
        Ok(file) => file,
        Err((key, _)) => {
            return Outcome {
                metrics: None,
                status: Status::Invalid(key.clone()),
            }
        }
    };
    match catch_unwind(AssertUnwindSafe(|| crate::sim::run(file, "sweep"))) {
        Ok(Ok(result)) => Outcome::judge(&result.summary, works),
        Ok(Err(e)) => Outcome {
            metrics: None,
            status: Status::Invalid(e.field().unwrap_or("config").to_string()),
        },
        Err(_) => Outcome {
            metrics: None,
            status: Status::Panicked,
        },
    }
}

/// Progress reporting shared by the workers.
struct Progress {
    total: usize,
    done: AtomicUsize,
    started: Instant,
}

impl Progress {
    fn one_done(&self) {
        let done = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        // log when the tenth (or the end) is crossed
        if done * 10 / self.total != (done - 1) * 10 / self.total || done == self.total {
            let elapsed_s = self.started.elapsed().as_secs_f64();
            let eta_s = elapsed_s / done as f64 * (self.total - done) as f64;
            tracing::info!(
                "sweep: {done}/{} runs ({} %), {elapsed_s:.1} s, ETA {eta_s:.1} s",
                self.total,
                done * 100 / self.total
            );
        }
    }
}

/// Runs every point on `jobs` threads (at least 1, at most one per point); the outcomes in
/// the points' order.
pub fn execute(points: &[Point], works: &Works, jobs: usize) -> Vec<Outcome> {
    let total = points.len();
    if total == 0 {
        return Vec::new();
    }
    warn_invalid(points);
    let jobs = jobs.clamp(1, total);
    let next = AtomicUsize::new(0);
    let progress = Progress {
        total,
        done: AtomicUsize::new(0),
        started: Instant::now(),
    };
    let mut slots: Vec<Option<Outcome>> = vec![None; total];
    std::thread::scope(|scope| {
        let workers: Vec<_> = (0..jobs)
            .map(|_| {
                scope.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= total {
                            break mine;
                        }
                        mine.push((i, run_point(&points[i], works)));
                        progress.one_done();
                    }
                })
            })
            .collect();
        for worker in workers {
            for (i, outcome) in worker.join().unwrap_or_default() {
                slots[i] = Some(outcome);
            }
        }
    });
    slots
        .into_iter()
        .map(|slot| {
            slot.unwrap_or(Outcome {
                metrics: None,
                status: Status::Panicked,
            })
        })
        .collect()
}

/// One warning per config key the daemon refuses some points for.
fn warn_invalid(points: &[Point]) {
    let mut seen: Vec<(&str, usize, &str)> = Vec::new();
    for point in points {
        if let Err((key, reason)) = &point.file {
            match seen.iter_mut().find(|(k, _, _)| k == key) {
                Some(entry) => entry.1 += 1,
                None => seen.push((key, 1, reason)),
            }
        }
    }
    for (_, count, reason) in seen {
        tracing::warn!("sweep: {count} points not run, the daemon refuses their config: {reason}");
    }
}
