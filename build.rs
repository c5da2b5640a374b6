//! Compiles proto/viapoint/v1/*.proto into the gRPC service's Rust types
//! at build time, with protox (a protobuf compiler in Rust): a fresh
//! machine needs no protoc, and no generated code is kept in the tree that
//! could drift from the .proto files.

use std::path::PathBuf;

const PROTO_ROOT: &str = "proto";
const FILES: &[&str] = &[
    "viapoint/v1/common.proto",
    "viapoint/v1/skeleton.proto",
    "viapoint/v1/plan.proto",
    "viapoint/v1/mobility.proto",
    "viapoint/v1/planner.proto",
];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed={PROTO_ROOT}");
    for f in FILES {
        println!("cargo:rerun-if-changed={PROTO_ROOT}/{f}");
    }
    let out = PathBuf::from(std::env::var("OUT_DIR")?);

    let mut compiler = protox::Compiler::new([PROTO_ROOT])?;
    // Comments travel with the descriptors, so reflection clients
    // (grpcurl describe) show the units.
    compiler.include_source_info(true).include_imports(true);
    compiler.open_files(FILES)?;
    // Served by gRPC reflection.
    std::fs::write(out.join("viapoint_descriptor.bin"), compiler.encode_file_descriptor_set())?;

    tonic_prost_build::configure()
        .build_server(true)
        .build_client(true)
        // The tests' clients bring their own channel; the library has no transport.
        .build_transport(false)
        // Pose maps in a stable order.
        .btree_map(".")
        // Garbage for a message is INVALID_ARGUMENT, not INTERNAL.
        .codec_path("crate::service::grpc::codec::ProtobufCodec")
        .compile_fds(compiler.file_descriptor_set())?;
    Ok(())
}
