//! Compiles `proto/sph_cosim/v1/cosim.proto` with the pure-Rust `protox` compiler (no `protoc` needed) and
//! generates the tonic server and client. The encoded descriptor set is also written to `OUT_DIR` for gRPC
//! server reflection.

use std::path::PathBuf;

use protox::prost::Message;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let proto = "proto/sph_cosim/v1/cosim.proto";
    println!("cargo:rerun-if-changed={proto}");
    let fds = protox::compile([proto], ["proto"])?;
    let out_dir = PathBuf::from(std::env::var("OUT_DIR")?);
    std::fs::write(
        out_dir.join("sph_cosim_v1_descriptor.bin"),
        fds.encode_to_vec(),
    )?;
    tonic_prost_build::configure()
        .build_server(true)
        .build_client(true)
        .compile_fds(fds)?;
    Ok(())
}
