//! What the host did to a measurement: the share of the machine's CPU time
//! that its hypervisor gave to other guests ("steal") while a benchmark ran.
//!
//! A virtual machine's cores are the host's to take back. On an
//! oversubscribed host a two-core guest can lose a fifth of its time this
//! way, and a CPU figure then says as much about the neighbours as about the
//! code. Linux counts the stolen time in `/proc/stat` (the eighth number of
//! the `cpu` line, in clock ticks); [`StealMeter`] reads it before and after
//! a run so that a report can say how much of the run the machine really
//! had, and how many threads the compute pool had. Elsewhere (no
//! `/proc/stat`), nothing is reported.

/// The machine's CPU time so far, summed over its cores, in clock ticks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CpuTimes {
    /// Every state: user, nice, system, idle, iowait, irq, softirq, steal.
    pub total: u64,
    /// Time the hypervisor ran something else while this guest wanted to run.
    pub steal: u64,
}

impl CpuTimes {
    /// The aggregate `cpu` line of a `/proc/stat` text. Kernels before 2.6.11
    /// have no steal column (read as 0); guest time is already inside user
    /// and nice, so its columns are not added again. `None` when there is no
    /// such line or a number does not parse.
    pub fn parse(stat: &str) -> Option<Self> {
        let line = stat.lines().find(|l| l.split_whitespace().next() == Some("cpu"))?;
        let fields: Vec<u64> = line
            .split_whitespace()
            .skip(1)
            .take(8)
            .map(|f| f.parse().ok())
            .collect::<Option<_>>()?;
        if fields.len() < 4 {
            return None;
        }
        Some(Self {
            total: fields.iter().sum(),
            steal: fields.get(7).copied().unwrap_or(0),
        })
    }

    /// This machine's, where it has a `/proc/stat`.
    pub fn read() -> Option<Self> {
        Self::parse(&std::fs::read_to_string("/proc/stat").ok()?)
    }

    /// The share of the time between `earlier` and `self` that was stolen,
    /// in [0, 1]; `None` if no time passed (or the counters went back).
    pub fn steal_share_since(&self, earlier: &Self) -> Option<f64> {
        let total = self.total.checked_sub(earlier.total)?;
        let steal = self.steal.checked_sub(earlier.steal)?;
        (total > 0).then(|| (steal as f64 / total as f64).min(1.0))
    }
}

/// Steal over a run: started before it, read after.
#[derive(Debug, Clone, Copy)]
pub struct StealMeter {
    start: Option<CpuTimes>,
}

impl StealMeter {
    /// Reads the counters now.
    pub fn start() -> Self {
        Self {
            start: CpuTimes::read(),
        }
    }

    /// The share of the machine's CPU time stolen since [`Self::start`].
    pub fn share(&self) -> Option<f64> {
        self.start
            .zip(CpuTimes::read())
            .and_then(|(a, b)| b.steal_share_since(&a))
    }

    /// One sentence for a report, or `None` where the host says nothing.
    pub fn sentence(&self) -> Option<String> {
        self.share().map(|s| {
            format!(
                "Host: {} logical CPUs{}; {:.1} % of their time during the run was stolen by the hypervisor (`/proc/stat`).",
                std::thread::available_parallelism().map_or(0, |n| n.get()),
                pool_clause(bevy_tasks::ComputeTaskPool::try_get().map(|p| p.thread_num())),
                100.0 * s
            )
        })
    }
}

/// ", a compute pool of n threads" for a report, where the pool is made
/// (its size may differ from the CPUs: `ENGINE_COMPUTE_THREADS`).
fn pool_clause(threads: Option<usize>) -> String {
    threads.map_or_else(String::new, |n| {
        format!(", a compute pool of {n} thread{}", if n == 1 { "" } else { "s" })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    // The first lines of a real guest's /proc/stat, two cores, at two moments.
    const BEFORE: &str = "cpu  4705 12 1830 136880 94 0 61 1320 0 0\n\
                          cpu0 2350 6 915 68440 47 0 30 660 0 0\n\
                          intr 1 2 3\n";
    const AFTER: &str = "cpu  5105 12 1850 137040 94 0 63 1420 0 0\n\
                         cpu0 2550 6 925 68520 47 0 31 710 0 0\n";

    #[test]
    fn a_report_names_the_pools_threads_where_there_is_a_pool() {
        assert_eq!(pool_clause(None), "");
        assert_eq!(pool_clause(Some(1)), ", a compute pool of 1 thread");
        assert_eq!(pool_clause(Some(15)), ", a compute pool of 15 threads");
    }

    #[test]
    fn the_aggregate_line_is_read_and_guest_time_not_added_twice() {
        let t = CpuTimes::parse(BEFORE).expect("BEFORE parses");
        // 4705 + 12 + 1830 + 136880 + 94 + 0 + 61 + 1320, by hand.
        assert_eq!(t.total, 144_902);
        assert_eq!(t.steal, 1320);
        // With guest columns non-zero, the total is the same.
        let guest = "cpu  4705 12 1830 136880 94 0 61 1320 500 7\n";
        assert_eq!(CpuTimes::parse(guest), Some(t));
    }

    #[test]
    fn the_share_is_the_steal_over_the_time_between_two_readings() {
        let (a, b) = (
            CpuTimes::parse(BEFORE).expect("BEFORE parses"),
            CpuTimes::parse(AFTER).expect("AFTER parses"),
        );
        // Between them: 400 + 0 + 20 + 160 + 0 + 0 + 2 + 100 = 682 ticks, 100 stolen.
        let share = b.steal_share_since(&a).expect("time passed");
        assert!((share - 100.0 / 682.0).abs() < 1e-12, "{share}");
        assert_eq!(a.steal_share_since(&a), None, "no time passed");
        assert_eq!(a.steal_share_since(&b), None, "counters went back");
    }

    #[test]
    fn texts_without_a_usable_cpu_line_give_nothing() {
        assert_eq!(CpuTimes::parse(""), None);
        assert_eq!(CpuTimes::parse("cpu0 1 2 3 4 5 6 7 8\n"), None);
        assert_eq!(CpuTimes::parse("cpu 1 2 x 4\n"), None);
        assert_eq!(CpuTimes::parse("cpu 1 2 3\n"), None);
        // An old kernel without the steal column: no steal, still a total.
        assert_eq!(
            CpuTimes::parse("cpu 1 2 3 4 5 6 7\n"),
            Some(CpuTimes { total: 28, steal: 0 })
        );
    }

    #[test]
    fn a_meter_on_linux_reads_a_share_between_zero_and_one() {
        let meter = StealMeter::start();
        // Spend a little time so that the counters move.
        let mut x = 0u64;
        let until = std::time::Instant::now() + std::time::Duration::from_millis(50);
        while std::time::Instant::now() < until {
            x = x.wrapping_add(std::hint::black_box(1));
        }
        assert!(x > 0);
        match (cfg!(target_os = "linux"), meter.share()) {
            (true, Some(s)) => assert!((0.0..=1.0).contains(&s), "{s}"),
            (true, None) => panic!("Linux has /proc/stat, and 50 ms moved its counters"),
            (false, s) => assert_eq!(s, None),
        }
    }
}
