//! Measurements of running processes and of latency samples: percentiles, CPU time and
//! memory from /proc.

use serde::Serialize;

/// p50, p99, p99.9 and the maximum of a set of values.
#[derive(Serialize, Default, Clone, Copy, Debug, PartialEq)]
pub struct Percentiles {
    pub p50: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
}

impl Percentiles {
    /// What consumers report when nothing arrived.
    pub const NAN: Percentiles = Percentiles { p50: f64::NAN, p99: f64::NAN, p999: f64::NAN, max: f64::NAN };
}

/// p50, p99, p99.9 and max of `values` (sorted in place), if there are any.
pub fn percentiles(values: &mut [f64]) -> Option<Percentiles> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let q = |q: f64| values[((values.len() - 1) as f64 * q).round() as usize];
    Some(Percentiles { p50: q(0.5), p99: q(0.99), p999: q(0.999), max: q(1.0) })
}

/// What a process has used so far.
#[derive(Serialize, Default, Clone, Copy, Debug)]
pub struct ProcessUse {
    pub cpu_seconds: f64,
    pub peak_rss_mib: f64,
}

/// CPU seconds (user + system) and peak resident memory of a live process, from /proc.
pub fn process_use(pid: u32) -> Option<ProcessUse> {
    let (_, cpu_seconds) = stat_cpu(&std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?)?;
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let hwm_kib: f64 = status.lines().find(|l| l.starts_with("VmHWM:"))?.split_whitespace().nth(1)?.parse().ok()?;
    Some(ProcessUse { cpu_seconds, peak_rss_mib: hwm_kib / 1024.0 })
}

/// CPU seconds (user + system) of each thread of a live process, summed over threads of the
/// same name (Zenoh's and tokio's pools name theirs alike), from /proc.
pub fn thread_cpu(pid: u32) -> std::collections::BTreeMap<String, f64> {
    let mut by_name = std::collections::BTreeMap::new();
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else { return by_name };
    for task in tasks.flatten() {
        let Ok(stat) = std::fs::read_to_string(task.path().join("stat")) else { continue };
        let Some((name, cpu)) = stat_cpu(&stat) else { continue };
        *by_name.entry(name.to_string()).or_insert(0.0) += cpu;
    }
    by_name
}

/// The command (or thread) name and CPU seconds of a /proc `stat` line.
fn stat_cpu(stat: &str) -> Option<(&str, f64)> {
    let (head, after) = stat.rsplit_once(')')?;
    let name = &head[head.find('(')? + 1..];
    // Fields after the parenthesised name; utime and stime are the 12th and 13th.
    let fields: Vec<&str> = after.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    // SAFETY: sysconf has no memory effects.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    Some((name, ticks / hz.max(1.0)))
}

/// Current resident memory of a process in MiB.
pub fn resident_mib(pid: u32) -> Option<f64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kib: f64 = status.lines().find(|l| l.starts_with("VmRSS:"))?.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// Latency in ms per half second of capture time: (seconds, p50, p99, max), from
/// (capture, received) nanosecond pairs.
pub fn latency_over_time(samples: &[(u64, u64)]) -> Vec<(f64, f64, f64, f64)> {
    let t0 = samples.iter().map(|s| s.0).min().unwrap_or(0);
    let mut buckets: std::collections::BTreeMap<u64, Vec<f64>> = Default::default();
    for (c, r) in samples {
        buckets.entry((c - t0) / 500_000_000).or_default().push(r.saturating_sub(*c) as f64 / 1e6);
    }
    buckets
        .into_iter()
        .map(|(k, mut v)| {
            let p = percentiles(&mut v).unwrap_or_default();
            (k as f64 * 0.5, p.p50, p.p99, p.max)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_pick_ranks_and_buckets_split_half_seconds() {
        let mut v: Vec<f64> = (1..=1000).rev().map(f64::from).collect();
        let p = percentiles(&mut v).unwrap();
        assert_eq!((p.p50, p.p99, p.p999, p.max), (501.0, 990.0, 999.0, 1000.0));
        assert!(percentiles(&mut []).is_none());
        let samples = [(0, 1_000_000), (100, 3_000_100), (600_000_000, 602_000_000)];
        let over = latency_over_time(&samples);
        assert_eq!(over.len(), 2);
        assert_eq!(over[0].0, 0.0);
        assert_eq!(over[0].3, 3.0);
        assert_eq!((over[1].0, over[1].1), (0.5, 2.0));
    }
}
