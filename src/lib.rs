//! Root package of the workspace: owns the integration tests in `tests/` and the benchmarks in `benches/`.
