//! The raw socket at the ring's edge: one `AF_PACKET` socket bound to an
//! interface for EtherType 0x88A4, non-blocking, with the qdisc bypassed
//! (`PACKET_QDISC_BYPASS`: replies go straight to the driver). Linux only.
//! Everything else of the ring is socket-free and tested without one.
#![allow(
    unsafe_code,
    reason = "AF_PACKET sockets are reached through libc; each call's buffers and lengths are checked below"
)]

use crate::frame::ETHERTYPE;
use std::ffi::CString;
use std::io;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};

/// `SIOCGSTAMPNS` (linux/sockios.h): the last packet's receive time as a
/// timespec; not in the libc crate.
const SIOCGSTAMPNS: libc::Ioctl = 0x8907;

/// A packet socket bound to one interface.
#[derive(Debug)]
pub struct RawSocket {
    fd: OwnedFd,
    ifindex: i32,
}

fn check(r: libc::c_int) -> io::Result<libc::c_int> {
    if r < 0 {
        Err(io::Error::last_os_error())
    } else {
        Ok(r)
    }
}

fn address(ifindex: i32) -> libc::sockaddr_ll {
    libc::sockaddr_ll {
        sll_family: libc::AF_PACKET as u16,
        sll_protocol: ETHERTYPE.to_be(),
        sll_ifindex: ifindex,
        sll_hatype: 0,
        sll_pkttype: 0,
        sll_halen: 0,
        sll_addr: [0; 8],
    }
}

/// One received frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Received {
    /// Its length.
    pub len: usize,
    /// The kernel sent it (a packet socket sees its own frames too).
    pub outgoing: bool,
}

impl RawSocket {
    /// Opens and binds the socket (needs `CAP_NET_RAW`).
    ///
    /// # Errors
    /// The OS error: no such interface, no permission.
    pub fn open(interface: &str) -> io::Result<Self> {
        let name = CString::new(interface)
            .map_err(|_| io::Error::new(io::ErrorKind::InvalidInput, "NUL in interface name"))?;
        // SAFETY: `name` is a valid NUL-terminated string for the call.
        let ifindex = unsafe { libc::if_nametoindex(name.as_ptr()) };
        if ifindex == 0 {
            return Err(io::Error::last_os_error());
        }
        let ifindex = i32::try_from(ifindex)
            .map_err(|_| io::Error::new(io::ErrorKind::InvalidInput, "interface index"))?;
        // SAFETY: plain system call without pointers.
        let raw = check(unsafe {
            libc::socket(
                libc::AF_PACKET,
                libc::SOCK_RAW | libc::SOCK_NONBLOCK | libc::SOCK_CLOEXEC,
                i32::from(ETHERTYPE.to_be()),
            )
        })?;
        // SAFETY: `raw` is a fresh descriptor that nothing else owns.
        let fd = unsafe { OwnedFd::from_raw_fd(raw) };
        let sll = address(ifindex);
        // SAFETY: `sll` is a valid sockaddr_ll and its size is passed.
        check(unsafe {
            libc::bind(
                fd.as_raw_fd(),
                (&raw const sll).cast(),
                core::mem::size_of::<libc::sockaddr_ll>() as libc::socklen_t,
            )
        })?;
        let one: libc::c_int = 1;
        // SAFETY: `one` outlives the call, its size is passed. A refusal
        // (old kernel) only costs latency, so the result is ignored.
        let _ = unsafe {
            libc::setsockopt(
                fd.as_raw_fd(),
                libc::SOL_PACKET,
                libc::PACKET_QDISC_BYPASS,
                (&raw const one).cast(),
                core::mem::size_of::<libc::c_int>() as libc::socklen_t,
            )
        };
        Ok(Self { fd, ifindex })
    }

    /// The descriptor, to wait on (`pm_daemon::clock::wait_readable`).
    #[must_use]
    pub fn raw_fd(&self) -> i32 {
        self.fd.as_raw_fd()
    }

    /// Receives one frame into `buffer` without waiting; `None` if none
    /// is queued.
    ///
    /// # Errors
    /// The OS error.
    pub fn receive(&self, buffer: &mut [u8]) -> io::Result<Option<Received>> {
        let mut from = address(0);
        let mut from_len = core::mem::size_of::<libc::sockaddr_ll>() as libc::socklen_t;
        // SAFETY: `buffer` is valid for `buffer.len()` bytes, `from` for
        // `from_len`.
        let n = unsafe {
            libc::recvfrom(
                self.fd.as_raw_fd(),
                buffer.as_mut_ptr().cast(),
                buffer.len(),
                libc::MSG_DONTWAIT | libc::MSG_TRUNC,
                (&raw mut from).cast(),
                &raw mut from_len,
            )
        };
        if n < 0 {
            let e = io::Error::last_os_error();
            return match e.kind() {
                io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted => Ok(None),
                _ => Err(e),
            };
        }
        Ok(Some(Received {
            // MSG_TRUNC: a frame longer than the buffer reports its full
            // length; clamp, the frame parser then finds it malformed.
            len: (n as usize).min(buffer.len()),
            outgoing: from.sll_pkttype == libc::PACKET_OUTGOING,
        }))
    }

    /// The kernel's receive time of the last frame (`CLOCK_REALTIME`, ns).
    #[must_use]
    pub fn last_receive_time(&self) -> Option<u64> {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: SIOCGSTAMPNS writes one timespec into `ts`.
        let r = unsafe { libc::ioctl(self.fd.as_raw_fd(), SIOCGSTAMPNS, &raw mut ts) };
        if r < 0 {
            return None;
        }
        Some(ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64)
    }

    /// Sends one frame.
    ///
    /// # Errors
    /// The OS error.
    pub fn send(&self, frame: &[u8]) -> io::Result<()> {
        let to = address(self.ifindex);
        // SAFETY: `frame` is valid for its length, `to` for its size.
        let n = unsafe {
            libc::sendto(
                self.fd.as_raw_fd(),
                frame.as_ptr().cast(),
                frame.len(),
                0,
                (&raw const to).cast(),
                core::mem::size_of::<libc::sockaddr_ll>() as libc::socklen_t,
            )
        };
        if n < 0 {
            Err(io::Error::last_os_error())
        } else {
            Ok(())
        }
    }
}

/// `CLOCK_REALTIME` now (ns), the clock of [`RawSocket::last_receive_time`].
#[must_use]
pub fn realtime_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_REALTIME, &raw mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}
