//! The integration suites, one module each, in one test binary: the
//! library and the support code are linked once rather than once per suite.
//! `cargo test --test it SUITE::` runs one suite (e.g. `golden::`).
//!
//! The tests that measure the whole process's peak memory
//! (`tests/service_memory.rs`, `tests/service_stall.rs`) are binaries of
//! their own: here other suites run beside them in the same process.

mod support;

mod cli;
mod completeness;
mod docs_true;
mod engines;
mod errors_with_paths;
mod export_bvh;
mod export_gltf;
mod golden;
mod grpc_contract;
mod grpc_service;
mod import_bvh;
mod mix_sample;
mod openapi_defaults;
mod openapi_lint;
mod oracle;
mod paper;
mod pipeline;
mod placement;
mod rig_gltf;
mod service_compression;
mod service_contract_exact;
mod service_endpoints;
mod service_equivalence;
mod service_export;
mod service_import;
mod service_lifecycle;
mod service_openapi;
mod service_pool;
mod service_positions;
mod service_streaming;
mod service_viewer;
