//! The response time of a running `pm-ethercat ring`, seen from the
//! master's end of the wire: sends `COUNT` EtherCAT frames, one every
//! `PERIOD_US` µs (absolute deadlines), each a cyclic master's frame
//! (APRD of AL status, BRD of AL status, an LRW of 88 bytes: the four
//! drives' process image), waits for each reply and records the round
//! trip from before `sendto` to the return of `recvfrom` of the reply
//! (`CLOCK_MONOTONIC`): the ring's turnaround plus the veth pair both
//! ways. The ring's own exit line (`response_p50_us`, `response_p99_us`:
//! kernel receive timestamp to the return of its `sendto`) gives the
//! ring's share alone. docs/ethercat.md has the commands.
//!
//! The frames change nothing in the ring: reads, and an LRW at a logical
//! address (0x8000_0000) no FMMU maps, so it may run beside a master.
//!
//! ```text
//! target/release/examples/response_time IF [COUNT [PERIOD_US]]
//! ```

use pm_daemon::clock::{monotonic_ns, sleep_until, wait_readable};
use pm_daemon::stats::Histogram;
use pm_ethercat::frame::{ETHERNET_HEADER, ETHERTYPE};
use pm_ethercat::socket::RawSocket;
use std::process::ExitCode;

/// Bytes of the LRW: 4 × (5 output + 17 input bytes).
const PROCESS_IMAGE: usize = 88;

/// Appends one datagram (command, index, address, data length, more).
fn datagram(f: &mut Vec<u8>, command: u8, index: u8, address: u32, len: usize, more: bool) {
    f.push(command);
    f.push(index);
    f.extend_from_slice(&address.to_le_bytes());
    let lf = len as u16 | if more { 0x8000 } else { 0 };
    f.extend_from_slice(&lf.to_le_bytes());
    f.extend_from_slice(&[0, 0]); // IRQ
    f.resize(f.len() + len + 2, 0); // data, working counter
}

/// The frame (module docs), its index byte in each datagram `index`.
fn frame(index: u8) -> Vec<u8> {
    let mut f = vec![0xFF; 6];
    f.extend_from_slice(&[0x10, 0x10, 0x10, 0x10, 0x10, 0x10]);
    f.extend_from_slice(&ETHERTYPE.to_be_bytes());
    f.extend_from_slice(&[0, 0]); // EtherCAT header, below
    datagram(&mut f, 1, index, 0x0130_0000, 2, true);
    datagram(&mut f, 7, index, 0x0130_0000, 2, true);
    datagram(&mut f, 12, index, 0x8000_0000, PROCESS_IMAGE, false);
    let body = (f.len() - ETHERNET_HEADER - 2) as u16;
    f[ETHERNET_HEADER..ETHERNET_HEADER + 2].copy_from_slice(&(body | 0x1000).to_le_bytes());
    f
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(interface) = args.first() else {
        eprintln!("usage: response_time IF [COUNT [PERIOD_US]]");
        return ExitCode::from(2);
    };
    let number = |i: usize, default: u64| args.get(i).map_or(Some(default), |s| s.parse().ok());
    let (Some(count), Some(period_us)) = (number(1, 10_000), number(2, 1000)) else {
        eprintln!("response_time: COUNT and PERIOD_US are whole numbers");
        return ExitCode::from(2);
    };
    let socket = match RawSocket::open(interface) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("response_time: interface {interface}: {e}");
            return ExitCode::from(5);
        }
    };
    let mut round_trip = Histogram::new();
    let mut lost = 0u64;
    let mut buffer = [0u8; 2048];
    let mut next = monotonic_ns();
    for k in 0..count {
        next += period_us * 1000;
        sleep_until(next);
        let index = k as u8;
        let f = frame(index);
        let sent = monotonic_ns();
        if socket.send(&f).is_err() {
            lost += 1;
            continue;
        }
        let give_up = sent + 100_000_000;
        let answered = loop {
            if !wait_readable(socket.raw_fd(), give_up) {
                break None;
            }
            match socket.receive(&mut buffer) {
                // The reply: source MAC bit 1 set (an ESC's port 0), our index.
                Ok(Some(r))
                    if !r.outgoing
                        && r.len == f.len()
                        && buffer[6] & 0x02 != 0
                        && buffer[ETHERNET_HEADER + 3] == index =>
                {
                    break Some(monotonic_ns());
                }
                Ok(_) => {}
                Err(_) => break None,
            }
        };
        match answered {
            Some(t) => round_trip.record(t - sent),
            None => lost += 1,
        }
    }
    let [p50, p99, max] = round_trip.summary();
    println!(
        "response_time: frames={} lost={lost} round_trip_p50_us={:.1} round_trip_p99_us={:.1} \
         round_trip_max_us={:.1} period_us={period_us}",
        round_trip.count(),
        p50 as f64 / 1e3,
        p99 as f64 / 1e3,
        max as f64 / 1e3,
    );
    if lost == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}
