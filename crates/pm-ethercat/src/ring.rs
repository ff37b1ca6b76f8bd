//! The ring: four SubDevices (limbs 1–4 in ring order), their CiA 402
//! drives and the pm-sim plant behind them, on the ring's own SYNC0 clock.
//!
//! ## The plant (as the iceoryx2 emulator runs it, `pm_daemon::emulator`)
//! `pm_sim::scenario::plant_preset` of the preset and seed with the
//! paper's parameters, at rest at the start pose, its drives holding the
//! pose's static forces (`pm_sim::scenario::static_forces`), braked. Any
//! braked drive freezes the whole plant: on braking it is rebuilt at rest
//! where it is, holding its drive forces (the emulator's brake). The
//! realistic preset's one-sample computation delay is *not* added: on the
//! bus a command written after the inputs of SYNC0 `k` acts from SYNC0
//! `k + 1` on, which is that delay already; the bus is the only delay the
//! ring adds.
//!
//! ## The clock: SYNC0, never frames
//! The ring's SYNC0 is that of the first SubDevice (in ring order) whose
//! SYNC0 runs (DC activation 0x0981 with the cycle 0x09A0); while none
//! does, a free-running cycle of `[timing] cycle_us` from the start. The
//! ring sleeps to each SYNC0's absolute deadline (its local time) and
//! then, for every drive at once:
//! 1. checks the SyncManager watchdogs (an expiry faults the drive) and
//!    applies the scripted drive faults that are due ([`crate::bus_fault`]);
//! 2. advances the plant over the period that just ended with the forces
//!    latched at the previous SYNC0 (or keeps it frozen if any drive was
//!    braked);
//! 3. latches each drive's outputs and runs its state machine
//!    ([`crate::drive::Drive::latch`]): the forces of the next period;
//! 4. samples the inputs: position, velocity, torque, limb force and
//!    statusword into each SubDevice's SM3 buffer.
//!
//! Frames in between only read and write ESC memory ([`crate::frame`]);
//! no frame moves the plant. After step 4 the first SYNC0 at which all
//! four drives are in operation enabled anchors the scripted bus faults
//! (`[[fault]]`, [`crate::bus_fault`]), which [`Ring::exchange`] applies
//! to the frames. A deadline missed by more than a cycle is counted
//! (`overruns`) and the missed SYNC0s are not run; but time does not stop
//! for a late thread: the plant advances over every period since the
//! last SYNC0 it ran (at most [`MAX_CATCH_UP`]), with the torques then
//! latched, so the plant's time stays the bus's (DC) time, which the
//! gateway's feedback carries to the daemon (a first version advanced
//! one period per SYNC0 run: each overrun put the plant behind the
//! daemon's trajectory by a period, 0.3 mm of joint error on a loaded
//! machine).

use crate::bus_fault::{self, Before, BusFaults, Delivery, FaultError, FaultEvent};
use crate::cia402::State;
use crate::config::RingConfig;
use crate::drive::{Actuation, Drive, ERROR_PLANT, ERROR_WATCHDOG, Sensors};
use crate::esc::{Identity, SubDevice};
use crate::frame::{self, Outcome};
use pm_core::{JointVector, Params, Real, TaskVector};
use pm_sim::plant::{Plant, PlantConfig};
use pm_sim::scenario::{Preset, plant_preset, static_forces};

/// Periods a late SYNC0 catches up at most (module docs): a stall longer
/// than this (a stopped process) loses the rest.
pub const MAX_CATCH_UP: u64 = 1000;

/// Number of SubDevices (one per limb).
pub const LIMBS: usize = 4;

/// Counters of a ring's run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RingStats {
    /// EtherCAT frames answered.
    pub frames: u64,
    /// Frames ignored (not EtherCAT, or our own replies).
    pub ignored: u64,
    /// EtherCAT frames dropped as malformed.
    pub malformed: u64,
    /// SYNC0 events (plant cycles).
    pub sync0: u64,
    /// SYNC0 deadlines missed by more than a cycle.
    pub overruns: u64,
    /// Periods the plant advanced (or was held braked) over: the SYNC0s
    /// run plus those a late thread missed (module docs).
    pub plant_periods: u64,
    /// Times the plant was frozen by a brake.
    pub brakes: u64,
    /// SyncManager watchdog expiries.
    pub watchdog_expiries: u64,
    /// Scripted bus faults applied ([`crate::bus_fault`]).
    pub faults: u64,
    /// EtherCAT frames a bus fault left unanswered (lost, link down).
    pub lost: u64,
}

/// Why a ring cannot be built.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RingError {
    /// The plant could not be built at the start pose.
    #[error("plant: {0}")]
    Plant(#[from] pm_sim::plant::PlantError),
    /// A `[[fault]]` entry is invalid.
    #[error("{0}")]
    Fault(#[from] FaultError),
}

/// The ring (module docs).
#[derive(Debug)]
pub struct Ring {
    /// The SubDevices, limb 1 first.
    pub devices: [SubDevice; LIMBS],
    drives: [Drive; LIMBS],
    applied: [Actuation; LIMBS],
    plant_config: PlantConfig,
    plant: Plant,
    frozen: bool,
    faulted: bool,
    free_cycle_ns: u64,
    free_next: u64,
    /// The last SYNC0 due when the plant last advanced (local ns).
    last_deadline: Option<u64>,
    stats: RingStats,
    faults: BusFaults,
}

impl Ring {
    /// The ring of `config` with the plant of `preset` and `seed` at rest
    /// at `start` (braked), its clock at local time 0.
    ///
    /// # Errors
    /// [`RingError::Plant`] if the start pose is not a valid pose or
    /// cannot be held; [`RingError::Fault`] for a bad `[[fault]]`.
    pub fn new(
        config: &RingConfig,
        preset: Preset,
        seed: u64,
        start: &TaskVector,
    ) -> Result<Self, RingError> {
        let faults = BusFaults::new(&bus_fault::plan(&config.fault)?);
        let plant_config = plant_preset(preset, Params::paper(), seed);
        let hold = static_forces(&plant_config.params, start)?;
        let plant = Plant::new(plant_config, start, &hold)?;
        let id = &config.identity;
        let devices = core::array::from_fn(|i| {
            SubDevice::new(
                &Identity {
                    vendor_id: id.vendor_id,
                    product_code: id.product_code,
                    revision: id.revision,
                    serial: id.serial_base.wrapping_add(i as u32),
                    name: &id.name,
                    alias: i as u16 + 1,
                    rated_torque_mnm: config.drive.rated_torque_mnm(),
                    max_torque_permille: config.drive.max_torque_permille,
                },
                i as u16,
                LIMBS as u16,
                config.timing.sm_watchdog_ms,
            )
        });
        let free_cycle_ns = u64::from(config.timing.cycle_us) * 1000;
        let mut ring = Self {
            devices,
            drives: core::array::from_fn(|_| Drive::new(config.drive)),
            applied: [Actuation {
                force: 0.0,
                braked: true,
            }; LIMBS],
            plant_config,
            plant,
            frozen: true,
            faulted: false,
            free_cycle_ns,
            free_next: free_cycle_ns,
            last_deadline: None,
            stats: RingStats::default(),
            faults,
        };
        ring.sample();
        Ok(ring)
    }

    /// The counters.
    #[must_use]
    pub fn stats(&self) -> RingStats {
        RingStats {
            faults: self.faults.applied(),
            ..self.stats
        }
    }

    /// The scripted faults' anchor (local time of the first SYNC0 with all
    /// four drives in operation enabled), once there is one.
    #[must_use]
    pub fn fault_anchor(&self) -> Option<u64> {
        self.faults.anchor()
    }

    /// The next scripted fault applied and not yet reported, to print.
    pub fn next_fault_event(&mut self) -> Option<FaultEvent> {
        self.faults.next_event()
    }

    /// The plant (for tests and logging).
    #[must_use]
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The drives, limb 1 first.
    #[must_use]
    pub fn drives(&self) -> &[Drive; LIMBS] {
        &self.drives
    }

    /// Whether the plant is frozen (some drive braked).
    #[must_use]
    pub fn frozen(&self) -> bool {
        self.frozen
    }

    /// One received frame at local time `now` (ns), processed in place by
    /// the four SubDevices; the scripted bus faults left out (see
    /// [`Ring::exchange`]).
    pub fn handle_frame(&mut self, buffer: &mut [u8], len: usize, now: u64) -> Outcome {
        let outcome = frame::process(buffer, len, &mut self.devices, now);
        match outcome {
            Outcome::Reply(_) => self.stats.frames += 1,
            Outcome::Ignored => self.stats.ignored += 1,
            Outcome::Malformed => self.stats.malformed += 1,
        }
        outcome
    }

    /// One received frame (`buffer`, its first `len` bytes) at local time
    /// `now` (ns) as the wire sees it: processed in place by the
    /// SubDevices that a scripted fault does not silence, then corrupted,
    /// doubled or delayed as the faults say; `None`: no reply (ignored,
    /// malformed, or lost by a fault).
    pub fn exchange(&mut self, buffer: &mut [u8], len: usize, now: u64) -> Option<Delivery> {
        let frame = buffer.get(..len)?;
        let request = frame::inspect(frame);
        let skip = match self.faults.before(now, request) {
            Before::Drop => {
                if request.is_some() {
                    self.stats.lost += 1;
                }
                return None;
            }
            Before::Process { skip } => skip,
        };
        let outcome = frame::process_skipping(buffer, len, &mut self.devices, skip, now);
        match outcome {
            Outcome::Reply(n) => {
                self.stats.frames += 1;
                Some(self.faults.after(now, buffer.get_mut(..n)?))
            }
            Outcome::Ignored => {
                self.stats.ignored += 1;
                None
            }
            Outcome::Malformed => {
                self.stats.malformed += 1;
                None
            }
        }
    }

    /// Counts a reply that a fault's delay queue had no room for as lost.
    pub fn count_lost(&mut self) {
        self.stats.lost += 1;
    }

    /// The SYNC0 source: its next SYNC0 (local time) and cycle (ns).
    fn sync0(&self) -> Option<(u64, u64)> {
        self.devices
            .iter()
            .find_map(|d| Some((d.next_sync0_local()?, d.sync0_cycle()?)))
    }

    /// The local time of the next SYNC0 (module docs).
    #[must_use]
    pub fn next_deadline(&self) -> u64 {
        self.sync0().map_or(self.free_next, |(t, _)| t)
    }

    /// The SYNC0 event due at local time `now` (module docs, steps 1–4).
    pub fn tick(&mut self, now: u64) {
        let (deadline, cycle) = self.sync0().unwrap_or((self.free_next, self.free_cycle_ns));
        let cycle = cycle.max(1);
        if now > deadline.saturating_add(cycle) {
            self.stats.overruns += (now - deadline) / cycle;
        }
        self.stats.sync0 += 1;
        // 1. Watchdogs.
        for (esc, drive) in self.devices.iter_mut().zip(self.drives.iter_mut()) {
            if esc.check_watchdog(now) {
                self.stats.watchdog_expiries += 1;
                drive.fault(ERROR_WATCHDOG);
            }
        }
        for (drive, code) in self.drives.iter_mut().zip(self.faults.drive_faults(now)) {
            if let Some(code) = code {
                drive.fault(code);
            }
        }
        // 2. The plant over the periods that ended (module docs).
        let ts = cycle as Real * 1e-9;
        // The last SYNC0 due by now, on this tick's grid.
        let latest = deadline + now.saturating_sub(deadline) / cycle * cycle;
        let periods = self
            .last_deadline
            .map_or(1, |last| (latest.saturating_sub(last) + cycle / 2) / cycle)
            .clamp(1, MAX_CATCH_UP);
        for _ in 0..periods {
            self.advance(ts);
        }
        self.stats.plant_periods += periods;
        self.last_deadline = Some(latest);
        // 3. Latch the outputs.
        for (i, (esc, drive)) in self
            .devices
            .iter_mut()
            .zip(self.drives.iter_mut())
            .enumerate()
        {
            self.applied[i] = drive.latch(esc, now);
        }
        // 4. Sample the inputs.
        self.sample();
        for d in &mut self.devices {
            d.sync0_pulse(now);
        }
        let all_enabled = self
            .drives
            .iter()
            .all(|d| d.state() == State::OperationEnabled);
        self.faults.after_sync0(now, all_enabled);
        if self.sync0().is_none() {
            let missed = now.saturating_sub(self.free_next) / self.free_cycle_ns.max(1);
            self.free_next += (missed + 1) * self.free_cycle_ns;
        }
    }

    fn advance(&mut self, ts: Real) {
        let braked = self.faulted || self.applied.iter().any(|a| a.braked);
        if braked {
            if !self.frozen {
                self.frozen = true;
                self.stats.brakes += 1;
                // The emulator's brake: at rest where it is.
                if let Ok(p) = Plant::new(
                    self.plant_config,
                    &self.plant.task(),
                    &self.plant.drive_forces(),
                ) {
                    self.plant = p;
                }
            }
            return;
        }
        self.frozen = false;
        let force = JointVector::from_fn(|i, _| self.applied[i].force);
        if self.plant.advance(&force, ts).is_err() {
            self.faulted = true;
            for d in &mut self.drives {
                d.fault(ERROR_PLANT);
            }
        }
    }

    /// Step 4: the sensors into every SubDevice's inputs.
    fn sample(&mut self) {
        let m = self.plant.measure().ok();
        let transmitted = self.plant.transmitted_forces().ok();
        let drive_forces = self.plant.drive_forces();
        for i in 0..LIMBS {
            let limb_force = if i == 3 {
                m.as_ref().map_or(Real::NAN, |m| m.force)
            } else {
                transmitted.map_or(Real::NAN, |t| t[i])
            };
            let sensors = Sensors {
                length: m.as_ref().map_or(Real::NAN, |m| m.lengths[i]),
                rate: m.as_ref().map_or(Real::NAN, |m| m.rates[i]),
                drive_force: drive_forces[i],
                limb_force,
            };
            let braked = self.frozen || self.applied[i].braked;
            self.drives[i].sample(&mut self.devices[i], &sensors, braked);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pm_core::inverse_kinematics::inverse_kinematics;

    #[test]
    fn a_late_sync0_advances_the_plant_over_every_period_it_missed() {
        let config = RingConfig::default();
        let start = pm_core::trajectory::paper_trajectory(0.0).position;
        let mut ring = Ring::new(&config, Preset::Ideal, 0, &start).expect("ring");
        let cycle = u64::from(config.timing.cycle_us) * 1000;
        let mut periods = Vec::new();
        // On time, on time, 4.3 cycles late, on time again.
        for late in [0, 0, 4 * cycle + cycle * 3 / 10, 0] {
            let due = ring.next_deadline();
            ring.tick(due + late + 1000);
            periods.push(ring.stats().plant_periods);
        }
        assert_eq!(periods, [1, 2, 7, 8]);
        assert_eq!(ring.stats().sync0, 4);
        assert!(ring.stats().overruns >= 4);
    }

    #[test]
    fn sync0_samples_the_encoders_of_the_inverse_kinematics() {
        let config = RingConfig::default();
        let start = pm_core::trajectory::paper_trajectory(0.0).position;
        let mut ring = Ring::new(&config, Preset::Ideal, 0, &start).expect("ring");
        ring.tick(1_000_000);
        let lengths = inverse_kinematics(&Params::paper(), &start)
            .expect("ik")
            .lengths;
        for (i, d) in ring.devices.iter().enumerate() {
            let inc = d.od.value(0x6064, 0) as i32;
            let want = config.drive.increments_from_length(lengths[i]);
            assert!((inc - want).abs() <= 1, "limb {}: {inc} vs {want}", i + 1);
            assert!(ring.frozen(), "braked at start");
        }
    }
}

#[cfg(test)]
mod drive_tests {
    use super::*;
    use crate::registers as reg;

    /// Brings every SubDevice to Op by register writes (as a master would).
    fn to_op(ring: &mut Ring) {
        for d in &mut ring.devices {
            for (n, start, len, control) in [
                (0u16, 0x1000u16, 128u16, 0x26u8),
                (1, 0x1080, 128, 0x22),
                (2, 0x1100, 5, 0x64),
                (3, 0x1180, 17, 0x20),
            ] {
                let mut b = [0u8; 8];
                b[0..2].copy_from_slice(&start.to_le_bytes());
                b[2..4].copy_from_slice(&len.to_le_bytes());
                b[4] = control;
                b[6] = 1;
                assert!(d.write(reg::SM + 8 * n, &b, 0));
            }
            for state in [2u16, 4, 8] {
                assert!(d.write(reg::AL_CONTROL, &state.to_le_bytes(), 0));
            }
            assert_eq!(d.al_state(), crate::esc::AlState::Op);
        }
    }

    fn command(ring: &mut Ring, controlword: u16, torque: [i16; 4], now: u64) {
        for (d, t) in ring.devices.iter_mut().zip(torque) {
            let mut out = [0u8; 5];
            out[0..2].copy_from_slice(&controlword.to_le_bytes());
            out[2..4].copy_from_slice(&t.to_le_bytes());
            out[4] = 10;
            assert!(d.write(0x1100, &out, now));
        }
    }

    /// An EtherCAT frame of an LRW of 4 bytes (if `process_data`) and a
    /// BRD of the AL status, whose working counter counts the SubDevices
    /// that processed it.
    fn frame(process_data: bool) -> (Vec<u8>, usize) {
        let mut f = vec![0xFF; 6];
        f.extend_from_slice(&[0x10, 0, 0, 0, 0, 1, 0x88, 0xA4]);
        let body = if process_data { 16 + 14 } else { 14 };
        f.extend_from_slice(&(0x1000u16 | body).to_le_bytes());
        if process_data {
            f.extend_from_slice(&[12, 0, 0, 0, 1, 0, 4, 0x80, 0, 0, 0, 0, 0, 0, 0, 0]);
        }
        f.extend_from_slice(&[7, 1, 0, 0, 0x30, 0x01, 2, 0, 0, 0, 0, 0, 0, 0]);
        let wkc_at = f.len() - 2;
        (f, wkc_at)
    }

    /// The BRD's working counter of an exchange of `frame(process_data)`
    /// at `t`, or `None` if lost; and the delivery.
    fn brd_wkc(ring: &mut Ring, process_data: bool, t: u64) -> Option<(u16, Delivery)> {
        let (mut f, at) = frame(process_data);
        let n = f.len();
        let d = ring.exchange(&mut f, n, t)?;
        Some((u16::from_le_bytes([f[at], f[at + 1]]), d))
    }

    #[test]
    fn scripted_faults_start_at_the_first_all_enabled_sync0() {
        let text = r#"
[[fault]]
kind = "lose-frame"

[[fault]]
kind = "unanswered"
start_ms = 5
limb = 2

[[fault]]
kind = "drive-fault"
start_ms = 10
limb = 3
code = 0x2310

[[fault]]
kind = "slow"
start_ms = 20
count = 5
delay_us = 600
"#;
        let config = RingConfig::from_toml(text, std::path::Path::new("f.toml")).expect("config");
        let start = pm_core::trajectory::paper_trajectory(0.0).position;
        let mut ring = Ring::new(&config, Preset::Ideal, 0, &start).expect("ring");
        to_op(&mut ring);
        let ms = 1_000_000;
        let mut t = 0;
        for cw in [0x06, 0x07] {
            for _ in 0..5 {
                t += ms;
                command(&mut ring, cw, [0; 4], t);
                ring.tick(t);
                // Not enabled yet: no fault acts.
                assert_eq!(brd_wkc(&mut ring, true, t + 1).map(|r| r.0), Some(4));
            }
        }
        assert_eq!(ring.fault_anchor(), None);
        t += ms;
        command(&mut ring, 0x0F, [0; 4], t);
        ring.tick(t);
        let anchor = t;
        assert_eq!(ring.fault_anchor(), Some(anchor));
        // fault[0]: the next process-data frame is lost, not a mailbox-like one.
        assert_eq!(brd_wkc(&mut ring, false, anchor + 1).map(|r| r.0), Some(4));
        assert_eq!(brd_wkc(&mut ring, true, anchor + 2), None);
        assert_eq!(brd_wkc(&mut ring, true, anchor + 3).map(|r| r.0), Some(4));
        // fault[1]: limb 2 leaves one process-data frame unanswered.
        assert_eq!(
            brd_wkc(&mut ring, true, anchor + 5 * ms).map(|r| r.0),
            Some(3)
        );
        assert_eq!(
            brd_wkc(&mut ring, true, anchor + 5 * ms).map(|r| r.0),
            Some(4)
        );
        // fault[2]: drive 3 faults at the SYNC0 at 10 ms.
        for _ in 0..10 {
            t += ms;
            command(&mut ring, 0x0F, [0; 4], t);
            ring.tick(t);
        }
        let states: Vec<State> = ring.drives().iter().map(Drive::state).collect();
        assert_eq!(states[2], State::Fault, "{states:?}");
        assert_eq!(states[0], State::OperationEnabled);
        assert_eq!(ring.devices[2].od.value(0x603F, 0), 0x2310);
        // fault[3]: replies 600 µs late for 5 ms.
        let late = |ring: &mut Ring, t| brd_wkc(ring, false, t).map(|r| r.1.delay_ns);
        assert_eq!(late(&mut ring, anchor + 19 * ms), Some(0));
        assert_eq!(late(&mut ring, anchor + 20 * ms), Some(600_000));
        assert_eq!(late(&mut ring, anchor + 25 * ms), Some(0));
        let stats = ring.stats();
        assert_eq!((stats.faults, stats.lost), (4, 1));
        let events: Vec<String> = core::iter::from_fn(|| ring.next_fault_event())
            .map(|e| e.to_string())
            .collect();
        assert_eq!(events.len(), 4, "{events:?}");
        assert!(events[2].contains("kind=drive-fault fault=2 start_ms=10 at_ms=10.000"));
        assert!(events[1].contains("kind=unanswered") && events[1].contains("limb=2"));
    }

    #[test]
    fn enabled_drives_push_the_plant_and_disabled_ones_do_not() {
        let config = RingConfig::default();
        let start = pm_core::trajectory::paper_trajectory(0.0).position;
        let mut ring = Ring::new(&config, Preset::Ideal, 0, &start).expect("ring");
        to_op(&mut ring);
        let hold = static_forces(&Params::paper(), &start).expect("hold");
        let holds: [i16; 4] = core::array::from_fn(|i| config.drive.permille_from_force(hold[i]));
        let mut t = 0;
        let mut step = |ring: &mut Ring, cw: u16, torque: [i16; 4], n: usize| {
            for _ in 0..n {
                t += 1_000_000;
                command(ring, cw, torque, t);
                ring.tick(t);
            }
        };
        // Big torque while not enabled: nothing moves.
        let x0 = ring.plant().task();
        step(&mut ring, 0x06, [800; 4], 5);
        step(&mut ring, 0x07, [800; 4], 5);
        assert_eq!(ring.plant().task(), x0);
        assert!(ring.frozen());
        // Enabled with the hold torques: released after the brake delay,
        // and the platform stays close (the torque is quantised).
        step(&mut ring, 0x0F, holds, 100);
        assert!(!ring.frozen());
        for d in ring.drives() {
            assert_eq!(d.state(), crate::cia402::State::OperationEnabled);
        }
        let drift = (ring.plant().task() - x0).norm();
        assert!(drift < 2e-3, "drift {drift}");
        // More torque on every limb: the platform rises.
        let z = ring.plant().task()[0];
        let more: [i16; 4] = core::array::from_fn(|i| holds[i] + 20);
        step(&mut ring, 0x0F, more, 50);
        assert!(
            ring.plant().task()[0] > z + 1e-3,
            "rose {}",
            ring.plant().task()[0] - z
        );
    }
}
