//! Compiles `proto/` with a vendored protoc (no system protoc needed) and gives the binary
//! an rpath to libtorch, so that it runs without LD_LIBRARY_PATH.

use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let proto_root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../proto");
    let proto = proto_root.join("vacm/env/v1/env_service.proto");
    println!("cargo:rerun-if-changed={}", proto.display());
    std::env::set_var("PROTOC", protoc_bin_vendored::protoc_bin_path()?);
    tonic_prost_build::configure()
        .build_server(false) // the learner is only ever a client
        .compile_protos(&[proto], &[proto_root])?;

    // The code version every run records: `git describe`, or, where the source has no
    // .git (an image build), what VACM_GIT_DESCRIBE says.
    println!("cargo:rerun-if-env-changed=VACM_GIT_DESCRIBE");
    let version = std::process::Command::new("git")
        .args(["describe", "--always", "--dirty", "--tags"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .or_else(|| std::env::var("VACM_GIT_DESCRIBE").ok())
        .unwrap_or_else(|| "unknown".into());
    println!(
        "cargo:rustc-env=VACM_CODE_VERSION={} ({version})",
        env!("CARGO_PKG_VERSION")
    );
    println!("cargo:rerun-if-changed=../.git/HEAD");
    println!("cargo:rerun-if-changed=../.git/index");
    // An edit to the source makes the tree dirty without touching .git: describe again.
    println!("cargo:rerun-if-changed=src");

    // torch-sys exports where it found libtorch (links = "tch").
    if let Ok(lib) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        let lib = PathBuf::from(lib);
        // PyPI's torch needs libcudart and libcupti even on CPU; they sit beside it, in
        // site-packages/nvidia/cu13/lib.
        let nvidia = lib.join("../../nvidia/cu13/lib");
        for dir in [lib.clone(), nvidia] {
            println!("cargo:rustc-link-arg=-Wl,-rpath,{}", dir.display());
        }
        // --as-needed drops libtorch_cuda (no symbol of it is named): a binary meant for a
        // GPU keeps it explicitly. Build with VACM_CUDA=1 for that.
        println!("cargo:rerun-if-env-changed=VACM_CUDA");
        if std::env::var("VACM_CUDA").is_ok_and(|v| v == "1")
            && lib.join("libtorch_cuda.so").exists()
        {
            println!("cargo:rustc-link-arg=-Wl,--no-as-needed,-ltorch_cuda,--as-needed");
        }
    }
    Ok(())
}
