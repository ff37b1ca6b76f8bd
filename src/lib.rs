//! Root package of the workspace: owns the integration tests in `tests/` and the benchmarks in `benches/`,
//! and the host's half of the Cortex-M firmware check ([`embedded`]).

pub mod embedded;
