//! The MDLg workspace facade: the binaries (`circle`, `mdlg`), benchmarks and
//! end-to-end tests live in this package; the logic lives in the crates it
//! re-exports.
#![forbid(unsafe_code)]

pub use mdlg_core as core;

/// Path of a file under the repository's `assets/` folder.
pub fn asset(rel: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets")
        .join(rel)
}
