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

/// A time of `seconds` in whole periods at `rate_hz` (a drive's command
/// timeout, the saturation watchdog's time): the periods that fit in it,
/// at least one (a timeout shorter than a period acts at the first tick).
#[must_use]
pub fn whole_periods(seconds: f64, rate_hz: u32) -> u32 {
    let periods = (seconds * f64::from(rate_hz.max(1)) + 1e-9).floor();
    if periods.is_nan() || periods < 1.0 {
        1
    } else if periods >= f64::from(u32::MAX) {
        u32::MAX
    } else {
        periods as u32
    }
}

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
    fn a_timeout_in_time_is_the_same_time_at_every_rate() {
        // 50 ms: 10 periods at 200 Hz, 50 at 1 kHz, 500 at 10 kHz, 1000 at
        // 20 kHz; each is 50 ms of drive time.
        for (rate, periods) in [(200, 10), (1000, 50), (10_000, 500), (20_000, 1000)] {
            assert_eq!(whole_periods(0.05, rate), periods, "{rate} Hz");
            let t = f64::from(periods) / f64::from(rate);
            assert!((t - 0.05).abs() < 1e-12);
        }
        // Whole periods that fit, at least one; bad values give one.
        assert_eq!(whole_periods(0.0149, 200), 2);
        assert_eq!(whole_periods(1e-6, 1000), 1);
        assert_eq!(whole_periods(f64::NAN, 1000), 1);
        assert_eq!(whole_periods(-1.0, 1000), 1);
        assert_eq!(whole_periods(1e12, 20_000), u32::MAX);
    }

    #[test]
    fn sleeping_to_the_past_returns_and_time_advances() {
        let a = monotonic_ns();
        sleep_until(a.saturating_sub(1));
        sleep_until(a + 1000);
        assert!(monotonic_ns() >= a + 1000);
    }
}
