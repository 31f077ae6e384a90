//! The engine's own pool for its data-parallel loops: [`ForkJoin::map`]
//! hands each job of a list to whichever thread is free and returns the
//! results in order, the calling thread working beside the pool's.
//!
//! Why not bevy's compute pool, which the engine used before: a bevy scope
//! wakes its threads one after another (each woken thread wakes the next),
//! parks them again as soon as the queue is empty, and the caller waits for
//! the last task on a wake-up of its own. On the GPU machine's 16 cores
//! that cost 0.2–0.3 ms a parallel step (the spin of 100 000 spheres, 0.91
//! ms of work on one core, took 0.24–0.37 ms on 16; docs/perf/prepare-at-scale.md),
//! and a frame at 100 000 spheres has four such steps. Here the caller
//! wakes every sleeping thread at once, threads keep looking for work for
//! [`SPIN`] after each job before they sleep (a frame's parallel steps
//! follow each other closely, so the next step mostly finds them awake),
//! and the caller waits for the last job by spinning.
//!
//! Measured with `cargo bench -p engine --bench fork_join` on an H200
//! machine's host (16 cores, pools of 16 threads, 2026-12-24), 64 jobs a
//! list, this pool against bevy's: an empty list 15 µs against 74 back to
//! back and 32 against 58 after a pause of 1 ms; 64 jobs of 1 500 sines
//! each 159 µs against 289, and 206 against 450 after a pause. On the
//! two-core machine the empty list costs 7.5 µs against 26.
//!
//! One job list runs at a time: a second caller waits for the first. A job
//! that calls the pool again (from any thread of it) runs its inner list
//! on its own thread, so nesting cannot deadlock. A panic in a job is
//! caught, the other jobs still run, and the caller panics with it once
//! none is left.

#![allow(unsafe_code)] // One dereference, of the job being run; see `Job`.

use std::any::Any;
use std::cell::Cell;
use std::panic::{self, AssertUnwindSafe};
use std::ptr;
use std::sync::atomic::{AtomicBool, AtomicPtr, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, OnceLock, PoisonError};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

/// How long a pool thread keeps looking for the next job after its last
/// one before it sleeps, unless [`SPIN_VAR`] says otherwise.
pub const SPIN: Duration = Duration::from_micros(100);

/// The environment variable that sets [`SPIN`] for [`global`]'s pool, in
/// microseconds (0 to 100 000; 0 sleeps at once).
pub const SPIN_VAR: &str = "ENGINE_COMPUTE_SPIN_US";

thread_local! {
    /// Set on a pool's own threads, and on a caller while its jobs run.
    static INSIDE: Cell<bool> = const { Cell::new(false) };
}

/// The environment variable that sets the thread count of the process's
/// pools: this one ([`global`]) and bevy's (`app::compute_pool`).
pub const COMPUTE_THREADS_VAR: &str = "ENGINE_COMPUTE_THREADS";

/// The thread count of the process's pools: one a core this process may
/// run on (its CPU affinity counts), or [`COMPUTE_THREADS_VAR`]'s count; a
/// count that is refused is logged and one a core used instead.
pub fn thread_count() -> usize {
    let cores = thread::available_parallelism().map_or(1, usize::from);
    let var = std::env::var(COMPUTE_THREADS_VAR).ok();
    compute_threads(var.as_deref(), cores).unwrap_or_else(|e| {
        log::warn!("{e}; using {cores}, one a core");
        cores
    })
}

/// A pool's thread count: `var` (the value of [`COMPUTE_THREADS_VAR`], if
/// set) or one a core. A count must be a whole number from 1 to 1 024;
/// anything else is refused with the reason.
pub fn compute_threads(var: Option<&str>, cores: usize) -> Result<usize, String> {
    let Some(text) = var.map(str::trim).filter(|t| !t.is_empty()) else {
        return Ok(cores.max(1));
    };
    match text.parse::<usize>() {
        Ok(n @ 1..=1024) => Ok(n),
        _ => Err(format!(
            "{COMPUTE_THREADS_VAR}={text:?} is not a thread count (a whole number from 1 to 1024)"
        )),
    }
}

/// The process's pool: [`thread_count`] threads in all, the caller counted
/// as one, made on first use.
pub fn global() -> &'static ForkJoin {
    static POOL: OnceLock<ForkJoin> = OnceLock::new();
    POOL.get_or_init(|| {
        let spin = std::env::var(SPIN_VAR).ok();
        let spin = spin_from(spin.as_deref()).unwrap_or_else(|e| {
            log::warn!("{e}; using {} µs", SPIN.as_micros());
            SPIN
        });
        ForkJoin::new(thread_count(), spin)
    })
}

/// The spin a pool thread keeps after its last job: `var` (the value of
/// [`SPIN_VAR`], if set) in microseconds, or [`SPIN`]. Anything but a whole
/// number from 0 to 100 000 is refused with the reason.
pub fn spin_from(var: Option<&str>) -> Result<Duration, String> {
    let Some(text) = var.map(str::trim).filter(|t| !t.is_empty()) else {
        return Ok(SPIN);
    };
    match text.parse::<u64>() {
        Ok(us @ 0..=100_000) => Ok(Duration::from_micros(us)),
        _ => Err(format!(
            "{SPIN_VAR}={text:?} is not a spin in microseconds (a whole number from 0 to 100000)"
        )),
    }
}

/// A list of jobs being run: the function that runs job `i`, how many there
/// are, the next one to claim and how many are not finished.
struct Job<'a> {
    run: &'a (dyn Fn(usize) + Sync + 'a),
    count: usize,
    next: AtomicUsize,
    left: AtomicUsize,
    panic: Mutex<Option<Box<dyn Any + Send>>>,
}

impl Job<'_> {
    /// Claims jobs and runs them until none is left to claim.
    fn work(&self) {
        loop {
            let i = self.next.fetch_add(1, Ordering::Relaxed);
            if i >= self.count {
                return;
            }
            if let Err(p) = panic::catch_unwind(AssertUnwindSafe(|| (self.run)(i))) {
                self.panic
                    .lock()
                    .unwrap_or_else(PoisonError::into_inner)
                    .get_or_insert(p);
            }
            self.left.fetch_sub(1, Ordering::Release);
        }
    }
}

/// What the caller and the pool's threads share.
struct Shared {
    /// The job list being run, or null. A thread counts itself in `busy`
    /// before it reads this, and out after its last use of what it read;
    /// the caller clears it and waits for `busy` to reach 0 before its job
    /// list (which lives on its stack) goes.
    job: AtomicPtr<Job<'static>>,
    busy: AtomicUsize,
    /// Moves on for every job list, and to stop.
    epoch: AtomicU64,
    stop: AtomicBool,
    /// Threads asleep on `wake` (under `sleep`).
    sleepers: AtomicUsize,
    sleep: Mutex<()>,
    wake: Condvar,
    spin: Duration,
}

/// A fork-join pool; see the module's page. Dropping it stops and joins
/// its threads.
pub struct ForkJoin {
    shared: Arc<Shared>,
    /// One job list at a time.
    caller: Mutex<()>,
    threads: Vec<JoinHandle<()>>,
}

impl ForkJoin {
    /// A pool of `threads` in all, the caller counted as one (so
    /// `threads - 1` of its own; 0 or 1 runs everything on the caller),
    /// whose threads look for work for `spin` after each job before they
    /// sleep.
    pub fn new(threads: usize, spin: Duration) -> Self {
        let shared = Arc::new(Shared {
            job: AtomicPtr::new(ptr::null_mut()),
            busy: AtomicUsize::new(0),
            epoch: AtomicU64::new(0),
            stop: AtomicBool::new(false),
            sleepers: AtomicUsize::new(0),
            sleep: Mutex::new(()),
            wake: Condvar::new(),
            spin,
        });
        let threads = (1..threads.max(1))
            .filter_map(|k| {
                let shared = Arc::clone(&shared);
                thread::Builder::new()
                    .name(format!("fork-join {k}"))
                    .spawn(move || serve(&shared))
                    .map_err(|e| log::warn!("fork-join thread {k} not started: {e}"))
                    .ok()
            })
            .collect();
        Self {
            shared,
            caller: Mutex::new(()),
            threads,
        }
    }

    /// Threads that run jobs, the caller's included.
    pub fn threads(&self) -> usize {
        self.threads.len() + 1
    }

    /// `f(job)` for every job, in parallel, the results in the jobs' order.
    pub fn map<J: Send, U: Send>(&self, jobs: Vec<J>, f: impl Fn(J) -> U + Sync) -> Vec<U> {
        self.map_beside(jobs, f, || ()).0
    }

    /// [`Self::map`], and `here()` on the calling thread while the pool's
    /// threads start on the jobs (for a part that cannot go to another
    /// thread).
    pub fn map_beside<J: Send, U: Send, R>(
        &self,
        jobs: Vec<J>,
        f: impl Fn(J) -> U + Sync,
        here: impl FnOnce() -> R,
    ) -> (Vec<U>, R) {
        let count = jobs.len();
        let inputs: Vec<Mutex<Option<J>>> = jobs.into_iter().map(|j| Mutex::new(Some(j))).collect();
        let outputs: Vec<Mutex<Option<U>>> = (0..count).map(|_| Mutex::new(None)).collect();
        let run = |i: usize| {
            let job = inputs[i].lock().unwrap_or_else(PoisonError::into_inner).take();
            if let Some(job) = job {
                let out = f(job);
                *outputs[i].lock().unwrap_or_else(PoisonError::into_inner) = Some(out);
            }
        };
        let r = self.run(count, &run, here);
        let outputs = outputs
            .into_iter()
            .map(|o| o.into_inner().unwrap_or_else(PoisonError::into_inner))
            .map(|o| o.expect("every job ran: a job that panicked has panicked the caller"))
            .collect();
        (outputs, r)
    }

    /// Runs `run(i)` for `i` in `0..count` on the pool and `here()` on the
    /// calling thread, and returns once all have finished.
    fn run<R>(&self, count: usize, run: &(dyn Fn(usize) + Sync), here: impl FnOnce() -> R) -> R {
        if count <= 1 || self.threads.is_empty() || INSIDE.get() {
            let r = here();
            (0..count).for_each(run);
            return r;
        }
        let _one = self.caller.lock().unwrap_or_else(PoisonError::into_inner);
        let job = Job {
            run,
            count,
            next: AtomicUsize::new(0),
            left: AtomicUsize::new(count),
            panic: Mutex::new(None),
        };
        let s = &*self.shared;
        s.job.store(ptr::from_ref(&job).cast_mut().cast(), Ordering::SeqCst);
        s.epoch.fetch_add(1, Ordering::SeqCst);
        if s.sleepers.load(Ordering::SeqCst) > 0 {
            let _asleep = s.sleep.lock().unwrap_or_else(PoisonError::into_inner);
            s.wake.notify_all();
        }
        INSIDE.set(true);
        let r = panic::catch_unwind(AssertUnwindSafe(here));
        job.work();
        INSIDE.set(false);
        let mut waited = 0u32;
        while job.left.load(Ordering::Acquire) != 0 {
            back_off(&mut waited);
        }
        s.job.store(ptr::null_mut(), Ordering::SeqCst);
        while s.busy.load(Ordering::SeqCst) != 0 {
            back_off(&mut waited);
        }
        if let Some(p) = job.panic.into_inner().unwrap_or_else(PoisonError::into_inner) {
            panic::resume_unwind(p);
        }
        r.unwrap_or_else(|p| panic::resume_unwind(p))
    }
}

impl Drop for ForkJoin {
    fn drop(&mut self) {
        let s = &*self.shared;
        s.stop.store(true, Ordering::SeqCst);
        s.epoch.fetch_add(1, Ordering::SeqCst);
        {
            let _asleep = s.sleep.lock().unwrap_or_else(PoisonError::into_inner);
            s.wake.notify_all();
        }
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// Spins a while, then yields: for waits that are mostly short.
fn back_off(waited: &mut u32) {
    *waited = waited.saturating_add(1);
    if *waited < 1 << 12 {
        std::hint::spin_loop();
    } else {
        thread::yield_now();
    }
}

/// A pool thread: waits for a job list (spinning for `spin`, then asleep),
/// helps with it, and waits again, until the pool stops.
fn serve(s: &Shared) {
    INSIDE.set(true);
    // The epoch the pool began with, not the one now: a thread that starts
    // late must still see the lists (and the stop) that came before it.
    let mut seen = 0;
    loop {
        let since = Instant::now();
        let mut spins = 0u32;
        loop {
            let now = s.epoch.load(Ordering::Acquire);
            if now != seen {
                seen = now;
                break;
            }
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(64) && since.elapsed() >= s.spin {
                let mut asleep = s.sleep.lock().unwrap_or_else(PoisonError::into_inner);
                s.sleepers.fetch_add(1, Ordering::SeqCst);
                while s.epoch.load(Ordering::SeqCst) == seen && !s.stop.load(Ordering::SeqCst) {
                    asleep = s.wake.wait(asleep).unwrap_or_else(PoisonError::into_inner);
                }
                s.sleepers.fetch_sub(1, Ordering::SeqCst);
                seen = s.epoch.load(Ordering::SeqCst);
                break;
            }
            std::hint::spin_loop();
        }
        if s.stop.load(Ordering::SeqCst) {
            return;
        }
        s.busy.fetch_add(1, Ordering::SeqCst);
        let job = s.job.load(Ordering::SeqCst);
        // SAFETY: a non-null `job` points at the job list of a caller that
        // is inside `ForkJoin::run`: it clears the pointer only after every
        // job has finished, and then waits until `busy` is 0 before the
        // list goes. This thread counted itself in `busy` before it read
        // the pointer (both sequentially consistent), so either it read
        // null, or the caller sees it counted and waits for the count to
        // drop below, after this thread's last use of the list.
        if let Some(job) = unsafe { job.as_ref() } {
            job.work();
        }
        s.busy.fetch_sub(1, Ordering::SeqCst);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicU32;

    #[test]
    fn every_job_runs_once_and_results_come_back_in_order() {
        for threads in [1, 2, 5] {
            let pool = ForkJoin::new(threads, Duration::from_micros(50));
            assert_eq!(pool.threads(), threads);
            for count in [0usize, 1, 2, 7, 300] {
                let ran: Vec<AtomicU32> = (0..count).map(|_| AtomicU32::new(0)).collect();
                let out = pool.map((0..count).collect(), |i| {
                    ran[i].fetch_add(1, Ordering::Relaxed);
                    i * i + 1
                });
                assert_eq!(
                    out,
                    (0..count).map(|i| i * i + 1).collect::<Vec<_>>(),
                    "{threads} threads, {count} jobs"
                );
                assert!(
                    ran.iter().all(|r| r.load(Ordering::Relaxed) == 1),
                    "{threads} threads, {count} jobs"
                );
            }
        }
    }

    #[test]
    fn jobs_run_on_several_threads_and_the_caller_does_its_part() {
        let pool = ForkJoin::new(4, Duration::from_millis(5));
        let caller = thread::current().id();
        // Each job waits until four have started at once, so they must be
        // on four threads (the caller's and three of the pool's).
        let started = AtomicUsize::new(0);
        let (ids, here) = pool.map_beside(
            (0..4).collect(),
            |_: usize| {
                started.fetch_add(1, Ordering::SeqCst);
                let t0 = Instant::now();
                while started.load(Ordering::SeqCst) < 4 && t0.elapsed() < Duration::from_secs(10) {
                    std::hint::spin_loop();
                }
                thread::current().id()
            },
            || thread::current().id(),
        );
        assert_eq!(started.load(Ordering::SeqCst), 4);
        let mut distinct = ids.clone();
        distinct.sort_by_key(|id| format!("{id:?}"));
        distinct.dedup();
        assert_eq!(distinct.len(), 4, "{ids:?}");
        assert!(ids.contains(&caller));
        assert_eq!(here, caller);
    }

    #[test]
    fn mutable_pieces_are_written_in_place() {
        let pool = ForkJoin::new(3, SPIN);
        let mut values = vec![0u64; 10_000];
        let pieces: Vec<(usize, &mut [u64])> = values.chunks_mut(512).enumerate().collect();
        let sums = pool.map(pieces, |(k, piece)| {
            for (i, v) in piece.iter_mut().enumerate() {
                *v = (k * 512 + i) as u64 * 3;
            }
            piece.len()
        });
        assert_eq!(sums.iter().sum::<usize>(), 10_000);
        assert!(values.iter().enumerate().all(|(i, v)| *v == i as u64 * 3));
    }

    #[test]
    fn a_nested_call_runs_on_its_own_thread() {
        let pool = ForkJoin::new(3, SPIN);
        let out = pool.map((0..6u64).collect(), |k| {
            pool.map((0..k).collect(), |j| j + 1).iter().sum::<u64>()
        });
        assert_eq!(out, [0, 1, 3, 6, 10, 15]);
    }

    #[test]
    fn a_panicking_job_panics_the_caller_after_the_others_ran() {
        let pool = ForkJoin::new(3, SPIN);
        let ran = AtomicUsize::new(0);
        let caught = panic::catch_unwind(AssertUnwindSafe(|| {
            pool.map((0..40).collect(), |i: usize| {
                ran.fetch_add(1, Ordering::SeqCst);
                assert!(i != 17, "job 17 fails");
                i
            })
        }));
        let payload = caught.expect_err("the caller panics");
        assert_eq!(payload.downcast_ref::<&str>(), Some(&"job 17 fails"));
        assert_eq!(ran.load(Ordering::SeqCst), 40);
        // The pool still works afterwards.
        assert_eq!(pool.map(vec![1, 2, 3], |v| v * 2), [2, 4, 6]);
    }

    #[test]
    fn threads_that_fell_asleep_are_woken_for_the_next_list() {
        let pool = ForkJoin::new(3, Duration::ZERO);
        for _ in 0..50 {
            thread::sleep(Duration::from_micros(200));
            assert_eq!(pool.map((0..8).collect(), |v: u32| v + 1), (1..9).collect::<Vec<_>>());
        }
        assert_eq!(pool.shared.busy.load(Ordering::SeqCst), 0);
        assert!(pool.shared.job.load(Ordering::SeqCst).is_null());
    }

    #[test]
    fn callers_on_several_threads_take_turns() {
        let pool = ForkJoin::new(3, SPIN);
        thread::scope(|scope| {
            let runs: Vec<_> = (0..4u64)
                .map(|t| {
                    let pool = &pool;
                    scope.spawn(move || {
                        (0..200)
                            .map(|r| pool.map((0..16u64).collect(), |v| v * t + r).iter().sum::<u64>())
                            .sum::<u64>()
                    })
                })
                .collect();
            for (t, run) in runs.into_iter().enumerate() {
                let t = t as u64;
                // Σ_r Σ_v (v t + r) = 200 · 120 t + 16 · Σ_r r
                assert_eq!(run.join().expect("no panic"), 200 * 120 * t + 16 * 199 * 200 / 2);
            }
        });
    }

    #[test]
    fn a_pool_dropped_before_its_threads_start_still_stops() {
        // A thread that starts after the stop must see it, not wait for a
        // list that never comes (this hung before the first epoch was 0).
        for _ in 0..200 {
            drop(ForkJoin::new(4, Duration::ZERO));
        }
    }

    #[test]
    fn the_thread_count_is_one_a_core_unless_a_valid_count_is_set() {
        assert_eq!(compute_threads(None, 16), Ok(16));
        assert_eq!(compute_threads(Some(" "), 2), Ok(2));
        assert_eq!(compute_threads(None, 0), Ok(1), "a pool needs a thread");
        assert_eq!(compute_threads(Some("8"), 16), Ok(8));
        assert_eq!(
            compute_threads(Some(" 24 "), 16),
            Ok(24),
            "more threads than cores is allowed"
        );
        for bad in ["0", "-3", "1.5", "many", "1025", "99999999999999999999"] {
            let e = compute_threads(Some(bad), 16).expect_err(bad);
            assert!(e.contains(COMPUTE_THREADS_VAR) && e.contains(bad), "{e}");
        }
    }

    #[test]
    fn the_spin_setting_is_read_or_refused() {
        assert_eq!(spin_from(None), Ok(SPIN));
        assert_eq!(spin_from(Some(" ")), Ok(SPIN));
        assert_eq!(spin_from(Some("0")), Ok(Duration::ZERO));
        assert_eq!(spin_from(Some(" 250 ")), Ok(Duration::from_micros(250)));
        for bad in ["-1", "1.5", "100001", "fast"] {
            let e = spin_from(Some(bad)).expect_err(bad);
            assert!(e.contains(SPIN_VAR) && e.contains(bad), "{e}");
        }
    }
}
