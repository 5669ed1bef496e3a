//! Paths of the workspace's built binaries (the multi-process tests start them as processes).
//! `scripts/test` builds them with `cargo build --release --bins` before the tests run.

use std::path::PathBuf;

/// The workspace's `target` directory: `CARGO_TARGET_DIR` if set, else `<workspace>/target`.
pub fn target_dir() -> PathBuf {
    match std::env::var_os("CARGO_TARGET_DIR") {
        Some(dir) => PathBuf::from(dir),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target"),
    }
}

/// The path of binary `name` (e.g. `pneuma-plant`): `target/release/NAME` when built, else
/// `target/debug/NAME`; `None` when neither exists.
pub fn workspace_binary(name: &str) -> Option<PathBuf> {
    let target = target_dir();
    ["release", "debug"]
        .iter()
        .map(|profile| target.join(profile).join(name))
        .find(|path| path.is_file())
}
