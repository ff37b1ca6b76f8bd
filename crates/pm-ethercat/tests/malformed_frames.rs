//! Whatever arrives on the wire, the ring neither panics nor answers
//! garbage: random bytes, truncated and over-long datagrams, random
//! datagrams at random addresses (proptest). A well-formed frame of any
//! datagrams comes back with its length unchanged and bit 1 of the
//! source MAC set.

use pm_ethercat::config::RingConfig;
use pm_ethercat::frame::Outcome;
use pm_ethercat::ring::Ring;
use pm_sim::scenario::Preset;
use proptest::prelude::*;

fn ring() -> Ring {
    let start = pm_core::trajectory::paper_trajectory(0.0).position;
    Ring::new(&RingConfig::default(), Preset::Ideal, 0, &start).expect("ring")
}

fn frame_of(datagrams: &[(u8, u32, Vec<u8>)]) -> Vec<u8> {
    let mut f = vec![0xFF; 6];
    f.extend_from_slice(&[0x10, 0, 0, 0, 0, 1]);
    f.extend_from_slice(&0x88A4u16.to_be_bytes());
    let body: usize = datagrams.iter().map(|(_, _, d)| 12 + d.len()).sum();
    f.extend_from_slice(&((body as u16) | 0x1000).to_le_bytes());
    for (k, (cmd, addr, data)) in datagrams.iter().enumerate() {
        f.push(*cmd);
        f.push(k as u8);
        f.extend_from_slice(&addr.to_le_bytes());
        let more = if k + 1 < datagrams.len() { 0x8000 } else { 0 };
        f.extend_from_slice(&((data.len() as u16) | more).to_le_bytes());
        f.extend_from_slice(&[0, 0]);
        f.extend_from_slice(data);
        f.extend_from_slice(&[0, 0]);
    }
    f
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn random_bytes_never_panic(mut bytes in proptest::collection::vec(any::<u8>(), 0..1600)) {
        let mut r = ring();
        let n = bytes.len();
        if n > 13 {
            bytes[12] = 0x88;
            bytes[13] = 0xA4;
        }
        let _ = r.handle_frame(&mut bytes, n, 1000);
        // A claimed length beyond the buffer is no panic either.
        let _ = r.handle_frame(&mut bytes, n + 100, 1000);
    }

    #[test]
    fn any_datagrams_come_back_whole(
        datagrams in proptest::collection::vec(
            (0u8..16, any::<u32>(), proptest::collection::vec(any::<u8>(), 0..64)),
            1..8,
        )
    ) {
        let mut r = ring();
        let mut f = frame_of(&datagrams);
        let n = f.len();
        let out = r.handle_frame(&mut f, n, 5000);
        prop_assert_eq!(out, Outcome::Reply(n));
        prop_assert_eq!(f[6] & 0x02, 0x02);
        let mut t = 10_000;
        for _ in 0..3 {
            r.tick(t);
            t += 1_000_000;
        }
    }
}

#[test]
fn broadcast_read_counts_every_subdevice_and_truncation_is_dropped() {
    let mut r = ring();
    // BRD of the ESC type: all four answer, ORed, WKC 4.
    let mut f = frame_of(&[(7, 0, vec![0, 0])]);
    let n = f.len();
    assert_eq!(r.handle_frame(&mut f, n, 0), Outcome::Reply(n));
    assert_eq!(&f[n - 2..], &[4, 0]);
    assert_eq!(f[26], 0x11, "ESC type");
    // The same frame cut short is malformed.
    let mut g = frame_of(&[(7, 0, vec![0, 0])]);
    assert_eq!(r.handle_frame(&mut g, n - 3, 0), Outcome::Malformed);
    // Not EtherCAT.
    let mut h = frame_of(&[(7, 0, vec![0, 0])]);
    h[12] = 0x08;
    h[13] = 0x00;
    assert_eq!(r.handle_frame(&mut h, n, 0), Outcome::Ignored);
    assert_eq!(r.stats().malformed, 1);
}
