//! What the host did to a run: CPU time the hypervisor stole from this virtual machine.
//!
//! On a VM the hypervisor may run other guests on "our" cores; figures and deadline misses taken
//! under steal are not comparable with figures taken without, so the benchmark and every paced
//! run report it.

/// The `steal` counter of `/proc/stat` (all CPUs), in clock ticks; `None` where there is none.
pub fn steal_ticks() -> Option<u64> {
    let stat = std::fs::read_to_string("/proc/stat").ok()?;
    stat.lines().next()?.split_whitespace().nth(8)?.parse().ok()
}

/// Clock ticks of `/proc/stat` in seconds (`USER_HZ`).
pub fn ticks_to_s(ticks: u64) -> f64 {
    #[allow(unsafe_code)]
    // SAFETY: `sysconf` only reads a configuration value.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    ticks as f64 / if hz > 0 { hz as f64 } else { 100.0 }
}
