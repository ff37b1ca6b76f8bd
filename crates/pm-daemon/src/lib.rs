//! # pm-daemon: the controller PC's real-time loop, and a drive emulator
//!
//! The program that runs on the controller PC of the 2RPU-2SPR tilting head
//! (issue 7): it closes the loop between the four drives and the pm-core
//! hybrid force/position controller over zero-copy iceoryx2 services, and
//! records everything to an MCAP file with pm-sim's schemas.
//!
//! ## Processes and services
//! ```text
//!  pm-daemon (controller PC)                     drives (pm-daemon emulator, or real ones)
//!  ┌──────────────────────────────┐              ┌───────────────────────────────┐
//!  │ loop thread  ── command ────────────────────▶ command subscriber            │
//!  │  (wakes on   ◀─ feedback + event ──────────── plant (pm-sim), own clock,    │
//!  │   feedback)  ◀─ pose ──────────────────────── brake watchdog                │
//!  │   ▲ │ lock-free queues                       └───────────────────────────────┘
//!  │   │ ▼                                        │
//!  │ relay thread ── status, cycle, monitor/* ──▶ monitors (any number, any time)
//!  │              ◀─ reference, parameters, request ── planner / steering client
//!  │  loop ── bounded queue ──▶ recording thread ──▶ MCAP file
//!  └──────────────────────────────┘
//! ```
//! Services live under `pm/<prefix>/` ([`services`]); frames and their
//! checks are in [`frames`]. The drives own the cycle clock and the daemon
//! wakes on their feedback ([`daemon`] explains why); the loop talks only
//! to the drives, everything else goes through the [`relay`]; the state
//! machine is in [`state`]; the emulator in [`emulator`].
//!
//! With no arguments, `cargo run --release -p pm-daemon` starts the
//! emulator as a child process (`pm-daemon emulator`, a subcommand so that
//! `cargo run` builds it), runs the paper trajectory for 5 s at 1 kHz,
//! records `pm-daemon.mcap`, prints the loop statistics and the tracking
//! metrics, stops the child and exits 0. The configuration is in
//! [`config`]; iceoryx2 is pinned to 0.9 because 0.10 allocates on every
//! publish.
//!
//! `pm-daemon monitor --foxglove 127.0.0.1:8765` (module `live_view`, in the
//! default cargo feature `foxglove`) is a separate monitor process that
//! serves the daemon's cycle frames to Foxglove over WebSocket with the
//! recording's topics and schemas; the daemon's own process opens no
//! network socket.
#![deny(missing_docs)]

pub mod alloc_count;
pub mod clock;
pub mod config;
pub mod daemon;
pub mod emulator;
pub mod frames;
#[cfg(feature = "foxglove")]
pub mod live_view;
pub mod process;
pub mod realtime;
pub mod record;
pub mod relay;
pub mod services;
pub mod state;
pub mod stats;
pub mod steering;
pub mod supervision;
