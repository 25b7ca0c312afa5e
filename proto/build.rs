//! Compiles `tandem/v1/*.proto` with protoc (Debian's protobuf-compiler, which
//! `./dev` installs; `PROTOC` overrides) and writes the file descriptor set
//! that server reflection serves; `tandem/bench/v1/echo.proto`, the floor
//! benchmark's echo, is compiled apart from that set.

use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let protos = [
        "tandem/v1/common.proto",
        "tandem/v1/orchestrator.proto",
        "tandem/v1/datastore.proto",
        "tandem/v1/agent.proto",
        "tandem/v1/encoder.proto",
        "tandem/v1/trainer.proto",
        "tandem/v1/registry.proto",
        "tandem/v1/study.proto",
    ];
    let out = PathBuf::from(std::env::var("OUT_DIR")?);
    tonic_prost_build::configure()
        .file_descriptor_set_path(out.join("tandem_descriptor.bin"))
        // A job's gate is kept in the trainer's journal and shown by the web
        // UI as JSON, with the proto's field names.
        .type_attribute(
            "tandem.v1.Evaluation",
            "#[derive(serde::Serialize, serde::Deserialize)]",
        )
        .compile_protos(&protos, &["."])?;
    // The benchmark's echo: not in the descriptor set, as no server of
    // Tandem's serves it.
    let bench = ["tandem/bench/v1/echo.proto"];
    tonic_prost_build::configure().compile_protos(&bench, &["."])?;
    for proto in protos.iter().chain(&bench) {
        println!("cargo:rerun-if-changed={proto}");
    }
    Ok(())
}
