//! # pm-ethercat: EtherCAT for the head
//!
//! Two programs in one binary. `pm-ethercat gateway --interface IF
//! --prefix P` is the controller PC's EtherCAT MainDevice (ethercrab):
//! it brings four CiA 402 drives to OP and speaks the daemon's drive
//! services, so `pm-daemon --drives external --prefix P` commands real
//! drives ([`gateway`], [`gateway_run`], [`master`], [`gateway_config`],
//! [`capture`]); `pm-ethercat scan` shows what is on the ring. And:
//!
//! `pm-ethercat ring --interface IF` puts four emulated EtherCAT
//! SubDevices (limbs 1–4 in ring order) behind one raw socket, each a
//! CiA 402 drive in cyclic synchronous torque mode over CoE, with the
//! pm-sim plant of the 2RPU-2SPR head behind them: the drives that a
//! master (ethercrab, SOEM, TwinCAT, the project's gateway of issue 34)
//! can be brought up and tested against without hardware. docs/ethercat.md
//! lists the registers, objects and behaviours covered and those not.
//!
//! The modules follow the ESC's layout, each testable without a socket
//! (STYLE 23): [`registers`] (the register file), [`sii`] (the EEPROM
//! image and interface), [`esc`] (one SubDevice: AL state machine,
//! SyncManagers, FMMUs, watchdog, distributed clock), [`coe`] (the object
//! dictionary and SDO server), [`cia402`] (the power state machine),
//! [`drive`] (the drive behind a SubDevice), [`frame`] (datagrams and
//! working counters over the ring), [`ring`] (the four drives, the plant
//! and the SYNC0 clock); [`socket`] is the thin raw-socket adapter and
//! [`run`] the loop over it. [`bus_fault`] scripts faults on the wire
//! (lost, short, corrupt, duplicated and late replies, a faulting or
//! silent drive, a pulled cable) to test a master's supervision.
//! [`datasheet`] is the drive's scaling that the gateway reuses;
//! [`config`] the TOML configuration.
#![deny(missing_docs)]

pub mod bus_fault;
pub mod capture;
pub mod cia402;
pub mod coe;
pub mod config;
pub mod datasheet;
pub mod drive;
pub mod esc;
pub mod frame;
pub mod gateway;
pub mod gateway_config;
pub mod gateway_run;
pub mod master;
pub mod registers;
pub mod ring;
pub mod run;
pub mod sii;
pub mod socket;
