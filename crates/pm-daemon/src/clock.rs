//! The one clock of the stack: `CLOCK_MONOTONIC` in nanoseconds, shared by
//! every process on the host, and sleeping to absolute deadlines on it.
//!
//! A periodic loop sleeps until `start + k · period` (`clock_nanosleep`
//! with `TIMER_ABSTIME`), never for a fixed delay: a relative sleep adds
//! each cycle's compute time and wake-up latency to the period and drifts.
#![allow(
    unsafe_code,
    reason = "clock_gettime, clock_nanosleep and ppoll are libc calls; their arguments are valid stack values"
)]

/// Nanoseconds per second.
pub const NANOS_PER_SEC: u64 = 1_000_000_000;

/// `CLOCK_MONOTONIC` now (ns).
#[must_use]
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC exists on
    // every Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &raw mut ts) };
    u64::try_from(ts.tv_sec).unwrap_or(0) * NANOS_PER_SEC + u64::try_from(ts.tv_nsec).unwrap_or(0)
}

/// Sleeps until `CLOCK_MONOTONIC` reaches `deadline_ns` (returns at once if
/// it has), resuming after signals.
pub fn sleep_until(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: libc::time_t::try_from(deadline_ns / NANOS_PER_SEC).unwrap_or(libc::time_t::MAX),
        tv_nsec: libc::c_long::try_from(deadline_ns % NANOS_PER_SEC).unwrap_or(0),
    };
    loop {
        // SAFETY: `ts` is a valid timespec; the remainder pointer may be
        // null with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &raw const ts,
                core::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            return;
        }
    }
}

/// Waits until `fd` is readable or `CLOCK_MONOTONIC` reaches `deadline_ns`
/// (`ppoll`, nanosecond timeout, resumed after signals). Returns whether
/// `fd` became readable. Allocation-free: the loop's way to wait for an
/// iceoryx2 listener with a deadline, since iceoryx2 0.9's own timed wait
/// formats an error message (allocates) on every call.
#[must_use]
pub fn wait_readable(fd: i32, deadline_ns: u64) -> bool {
    loop {
        let now = monotonic_ns();
        if now >= deadline_ns {
            return false;
        }
        let left = deadline_ns - now;
        let timeout = libc::timespec {
            tv_sec: libc::time_t::try_from(left / NANOS_PER_SEC).unwrap_or(libc::time_t::MAX),
            tv_nsec: libc::c_long::try_from(left % NANOS_PER_SEC).unwrap_or(0),
        };
        let mut pfd = libc::pollfd {
            fd,
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one valid pollfd, a valid timeout, no signal mask.
        let rc = unsafe { libc::ppoll(&raw mut pfd, 1, &raw const timeout, core::ptr::null()) };
        if rc > 0 {
            return true;
        }
        if rc == 0 {
            return false;
        }
        if std::io::Error::last_os_error().raw_os_error() != Some(libc::EINTR) {
            return false;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sleeping_to_the_past_returns_and_time_advances() {
        let a = monotonic_ns();
        sleep_until(a.saturating_sub(1));
        sleep_until(a + 1000);
        assert!(monotonic_ns() >= a + 1000);
    }
}
