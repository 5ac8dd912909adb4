//! `--sched-fifo`: run the whole testbench under the real-time `SCHED_FIFO` policy.
//!
//! The orchestrator switches itself before it starts any thread or process; every thread it
//! starts and every component it spawns inherits the policy (Linux keeps it across fork and exec).
//! Under `SCHED_FIFO` a runnable testbench process is never preempted by ordinary processes, which
//! is what removes the scheduler-induced deadline misses of a paced run (see README).

use anyhow::{Result, bail};

/// Switches the calling process to `SCHED_FIFO` at `priority` (1..=99).
pub fn set_fifo(priority: i32) -> Result<()> {
    if !(1..=99).contains(&priority) {
        bail!("--sched-fifo: the priority must lie in 1..=99, got {priority}");
    }
    let param = libc::sched_param { sched_priority: priority };
    #[allow(unsafe_code)]
    // SAFETY: `sched_setscheduler` reads the `sched_param` we pass by reference for the duration of
    // the call and has no other memory effects; pid 0 means the calling thread.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc != 0 {
        let err = std::io::Error::last_os_error();
        bail!("--sched-fifo: cannot switch to SCHED_FIFO ({err}); it needs root or CAP_SYS_NICE");
    }
    Ok(())
}
