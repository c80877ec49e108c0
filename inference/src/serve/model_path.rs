//! Where the shipped checkpoint is: `inference/models/cpu.safetensors` of the repository the
//! running executable was built in (`<repo>/target/release/bdg-inference`), so `bdg demo` and
//! `bdg-inference` find it from any working directory. An executable outside a checkout falls
//! back to the checkout it was compiled from.

use std::path::{Path, PathBuf};

/// The shipped checkpoint, relative to the repository root.
pub const SHIPPED_MODEL: &str = "inference/models/cpu.safetensors";

/// The first ancestor of `executable`'s directory that is a checkout of this repository (it
/// holds `inference/Cargo.toml`), joined with [`SHIPPED_MODEL`].
pub fn shipped_model_beside(executable: &Path) -> Option<PathBuf> {
    executable
        .parent()?
        .ancestors()
        .find(|dir| dir.join("inference").join("Cargo.toml").is_file())
        .map(|repo| repo.join(SHIPPED_MODEL))
}

/// The shipped checkpoint for the running executable (the file need not exist: loading it says
/// so, naming the path).
pub fn shipped_model_path() -> PathBuf {
    std::env::current_exe()
        .ok()
        .and_then(|exe| shipped_model_beside(&exe))
        .unwrap_or_else(|| {
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("..")
                .join(SHIPPED_MODEL)
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_model_is_found_in_the_checkout_holding_the_executable() {
        let repo = tempfile::tempdir().expect("tempdir");
        std::fs::create_dir_all(repo.path().join("inference")).expect("mkdir");
        std::fs::write(repo.path().join("inference/Cargo.toml"), "").expect("write");
        let exe = repo.path().join("target/release/bdg-inference");
        assert_eq!(
            shipped_model_beside(&exe),
            Some(repo.path().join(SHIPPED_MODEL))
        );
        let elsewhere = tempfile::tempdir().expect("tempdir");
        assert_eq!(
            shipped_model_beside(&elsewhere.path().join("bin/bdg-inference")),
            None
        );
    }
}
