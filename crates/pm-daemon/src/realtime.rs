//! Real-time settings of the loop thread: `mlockall`, CPU pinning and
//! `SCHED_FIFO`, each only when the configuration asks for it. A refusal
//! (no `CAP_SYS_NICE`, no `RLIMIT_MEMLOCK`, a CPU that does not exist) is
//! reported as a warning and the loop runs without it: a development
//! machine must still run the stack, only with more jitter.
#![allow(
    unsafe_code,
    reason = "mlockall, sched_setaffinity and sched_setscheduler are libc calls on valid stack values"
)]

/// What to ask of the operating system ([`crate::config::Realtime`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RealtimeRequest {
    /// Lock all current and future pages in memory.
    pub lock_memory: bool,
    /// Pin the calling thread to this CPU.
    pub cpu: Option<usize>,
    /// `SCHED_FIFO` with this priority (1–99) for the calling thread.
    pub fifo_priority: Option<i32>,
}

/// Applies `request` to the calling thread (and, for `mlockall`, the whole
/// process). Returns one warning per refused setting; the loop goes on
/// without it.
#[must_use]
pub fn apply(request: &RealtimeRequest) -> Vec<String> {
    let mut warnings = Vec::new();
    let errno = || std::io::Error::last_os_error();
    if request.lock_memory {
        // SAFETY: plain flags.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
            warnings.push(format!(
                "realtime.lock_memory: mlockall refused ({}); pages may be swapped out",
                errno()
            ));
        }
    }
    if let Some(cpu) = request.cpu {
        // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET checks
        // nothing but we bound `cpu` below CPU_SETSIZE.
        let refused = if cpu >= libc::CPU_SETSIZE as usize {
            Some("CPU index beyond CPU_SETSIZE".to_owned())
        } else {
            unsafe {
                let mut set: libc::cpu_set_t = core::mem::zeroed();
                libc::CPU_SET(cpu, &mut set);
                (libc::sched_setaffinity(
                    0,
                    core::mem::size_of::<libc::cpu_set_t>(),
                    &raw const set,
                ) != 0)
                    .then(|| errno().to_string())
            }
        };
        if let Some(why) = refused {
            warnings.push(format!(
                "realtime.cpu = {cpu}: pinning refused ({why}); the loop may migrate between CPUs"
            ));
        }
    }
    if let Some(priority) = request.fifo_priority {
        let param = libc::sched_param {
            sched_priority: priority,
        };
        // SAFETY: `param` is a valid sched_param; pid 0 is the caller.
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &raw const param) } != 0 {
            warnings.push(format!(
                "realtime.fifo_priority = {priority}: SCHED_FIFO refused ({}); running under the default scheduler",
                errno()
            ));
        }
    }
    warnings
}
