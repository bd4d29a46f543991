//! Compiles `motion/v1/*.proto` with protox (pure Rust, no system `protoc`) and generates the
//! Rust types with tonic-prost-build. The encoded `FileDescriptorSet` is written to `OUT_DIR` so
//! recordings can embed the exact schema of this build.

use anyhow::Context as _;
use prost::Message as _;

const PROTOS: &[&str] = &[
    "motion/v1/types.proto",
    "motion/v1/service.proto",
    "motion/v1/zenoh.proto",
];

fn main() -> anyhow::Result<()> {
    for proto in PROTOS {
        println!("cargo:rerun-if-changed={proto}");
    }
    let descriptors = protox::compile(PROTOS, ["."]).context("compiling motion/v1 protos")?;
    let out_dir = std::path::PathBuf::from(std::env::var("OUT_DIR").context("OUT_DIR unset")?);
    std::fs::write(
        out_dir.join("motion_descriptor.bin"),
        descriptors.encode_to_vec(),
    )
    .context("writing the descriptor set")?;
    tonic_prost_build::configure()
        .compile_fds(descriptors)
        .context("generating Rust code from the descriptor set")?;
    Ok(())
}
