//! `--capture FILE`: the bus traffic as pcapng (Wireshark's format; its
//! EtherCAT dissector decodes the frames, link type Ethernet).
//!
//! The bus thread only copies each frame with its time into a
//! preallocated single-producer queue (`rtrb`, [`QUEUE_BYTES`]); a writer
//! thread of its own turns them into pcapng blocks and writes the file,
//! so the cyclic path neither allocates nor waits for the disk. A frame
//! that does not fit the queue is dropped and counted
//! ([`Capture::dropped`]).
//!
//! ## The file (pcapng, draft-ietf-opsawg-pcapng)
//! A section header block, one interface description block (link type
//! 1, Ethernet; `if_tsresol` 9: nanosecond timestamps; the interface's
//! name), then one enhanced packet block per frame with its
//! `CLOCK_REALTIME` time, every block padded to 32 bits, little endian.

use crate::socket::realtime_ns;
use std::io::Write;
use std::path::Path;

/// The queue's size (bytes): about 2 s of a 1 kHz cycle's two frames.
pub const QUEUE_BYTES: usize = 1 << 20;
/// Per frame in the queue: its length (u32) and time (u64).
const RECORD_HEADER: usize = 12;

/// A running capture.
#[derive(Debug)]
pub struct Capture {
    queue: rtrb::Producer<u8>,
    dropped: u64,
    writer: Option<std::thread::JoinHandle<std::io::Result<u64>>>,
}

fn pad4(n: usize) -> usize {
    n.div_ceil(4) * 4
}

fn block(out: &mut Vec<u8>, kind: u32, body: &[u8]) {
    let total = (12 + pad4(body.len())) as u32;
    out.extend_from_slice(&kind.to_le_bytes());
    out.extend_from_slice(&total.to_le_bytes());
    out.extend_from_slice(body);
    out.resize(out.len() + pad4(body.len()) - body.len(), 0);
    out.extend_from_slice(&total.to_le_bytes());
}

fn option(body: &mut Vec<u8>, code: u16, value: &[u8]) {
    body.extend_from_slice(&code.to_le_bytes());
    body.extend_from_slice(&(value.len() as u16).to_le_bytes());
    body.extend_from_slice(value);
    body.resize(body.len() + pad4(value.len()) - value.len(), 0);
}

/// The section header and interface description blocks.
#[must_use]
pub fn file_header(interface: &str) -> Vec<u8> {
    let mut out = Vec::new();
    let mut shb = Vec::new();
    shb.extend_from_slice(&0x1A2B_3C4D_u32.to_le_bytes());
    shb.extend_from_slice(&1u16.to_le_bytes());
    shb.extend_from_slice(&0u16.to_le_bytes());
    shb.extend_from_slice(&(-1i64).to_le_bytes());
    option(&mut shb, 4, b"pm-ethercat gateway"); // shb_userappl
    option(&mut shb, 0, &[]);
    block(&mut out, 0x0A0D_0D0A, &shb);
    let mut idb = Vec::new();
    idb.extend_from_slice(&1u16.to_le_bytes()); // LINKTYPE_ETHERNET
    idb.extend_from_slice(&0u16.to_le_bytes());
    idb.extend_from_slice(&0u32.to_le_bytes()); // no snap length limit
    option(&mut idb, 2, interface.as_bytes()); // if_name
    option(&mut idb, 9, &[9]); // if_tsresol: 10^-9 s
    option(&mut idb, 0, &[]);
    block(&mut out, 1, &idb);
    out
}

/// One enhanced packet block of `frame` at `time_ns` (ns since the epoch).
#[must_use]
pub fn packet_block(frame: &[u8], time_ns: u64) -> Vec<u8> {
    let mut epb = Vec::with_capacity(20 + frame.len() + 4);
    epb.extend_from_slice(&0u32.to_le_bytes()); // interface 0
    epb.extend_from_slice(&((time_ns >> 32) as u32).to_le_bytes());
    epb.extend_from_slice(&(time_ns as u32).to_le_bytes());
    epb.extend_from_slice(&(frame.len() as u32).to_le_bytes());
    epb.extend_from_slice(&(frame.len() as u32).to_le_bytes());
    epb.extend_from_slice(frame);
    epb.resize(20 + pad4(frame.len()), 0);
    let mut out = Vec::with_capacity(epb.len() + 12);
    block(&mut out, 6, &epb);
    out
}

impl Capture {
    /// Creates `path` and starts the writer thread.
    ///
    /// # Errors
    /// The file cannot be created or the thread not started.
    pub fn start(path: &Path, interface: &str) -> std::io::Result<Self> {
        let mut file = std::io::BufWriter::new(std::fs::File::create(path)?);
        file.write_all(&file_header(interface))?;
        let (queue, mut consumer) = rtrb::RingBuffer::<u8>::new(QUEUE_BYTES);
        let writer = std::thread::Builder::new()
            .name("pm-capture".into())
            .spawn(move || -> std::io::Result<u64> {
                let mut frames = 0;
                let mut frame = Vec::with_capacity(2048);
                loop {
                    let abandoned = consumer.is_abandoned();
                    while consumer.slots() >= RECORD_HEADER {
                        let mut header = [0u8; RECORD_HEADER];
                        for b in &mut header {
                            *b = consumer.pop().unwrap_or(0);
                        }
                        let len = u32::from_le_bytes([header[0], header[1], header[2], header[3]])
                            as usize;
                        let mut t = [0u8; 8];
                        t.copy_from_slice(&header[4..]);
                        // The producer writes a record in one chunk.
                        let chunk = consumer
                            .read_chunk(len)
                            .map_err(|_| std::io::Error::other("capture queue out of step"))?;
                        frame.clear();
                        frame.extend(chunk);
                        file.write_all(&packet_block(&frame, u64::from_le_bytes(t)))?;
                        frames += 1;
                    }
                    if abandoned {
                        file.flush()?;
                        return Ok(frames);
                    }
                    std::thread::sleep(core::time::Duration::from_millis(20));
                }
            })?;
        Ok(Self {
            queue,
            dropped: 0,
            writer: Some(writer),
        })
    }

    /// Queues `frame` with the time now; drops it (counted) when the queue
    /// is full. No allocation.
    pub fn frame(&mut self, frame: &[u8]) {
        let time = realtime_ns();
        let n = RECORD_HEADER + frame.len();
        match self.queue.write_chunk_uninit(n) {
            Ok(chunk) => {
                let header = (frame.len() as u32)
                    .to_le_bytes()
                    .into_iter()
                    .chain(time.to_le_bytes());
                chunk.fill_from_iter(header.chain(frame.iter().copied()));
            }
            Err(_) => self.dropped += 1,
        }
    }

    /// Frames dropped because the queue was full.
    #[must_use]
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Ends the capture: the writer drains the queue and closes the file;
    /// returns the frames written.
    ///
    /// # Errors
    /// The writer's I/O error.
    pub fn finish(mut self) -> std::io::Result<u64> {
        let writer = self.writer.take();
        drop(self);
        writer.map_or(Ok(0), |w| {
            w.join()
                .unwrap_or_else(|_| Err(std::io::Error::other("capture writer panicked")))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocks_are_padded_and_carry_their_length_twice() {
        let h = file_header("ecm");
        assert_eq!(h.len() % 4, 0);
        assert_eq!(&h[0..4], &0x0A0D_0D0A_u32.to_le_bytes());
        let shb_len = u32::from_le_bytes([h[4], h[5], h[6], h[7]]) as usize;
        assert_eq!(&h[shb_len - 4..shb_len], &h[4..8]);
        assert_eq!(&h[8..12], &0x1A2B_3C4D_u32.to_le_bytes());
        let p = packet_block(&[1, 2, 3, 4, 5], 0x1_0000_0002);
        assert_eq!(p.len(), 12 + 20 + 8);
        assert_eq!(&p[p.len() - 4..], &(p.len() as u32).to_le_bytes());
        assert_eq!(&p[12..16], &1u32.to_le_bytes(), "timestamp high");
        assert_eq!(&p[16..20], &2u32.to_le_bytes(), "timestamp low");
    }
}
