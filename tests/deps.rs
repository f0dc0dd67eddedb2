//! The role libraries and the in-process studies cannot do IPC: their normal dependency trees
//! (`cargo tree -e normal`, so dev-dependencies do not count) hold no iceoryx2, no srs-runtime,
//! no clap, no Zenoh, no serial port and no socket2. Those belong to the binaries, each in its
//! service's `shell/` package. The ZeroCopySend helpers srs-msgs re-exports (`iceoryx2-bb-*`) are
//! not the IPC crate and are allowed.

use std::path::Path;
use std::process::Command;

/// Every role library, the in-process closed loops, the figures, and the schema generator.
const LIBRARIES: [&str; 14] = [
    "srs-sim",
    "srs-sensing",
    "srs-controller",
    "srs-planner",
    "srs-tracker",
    "srs-radio",
    "srs-mocap",
    "srs-bridge",
    "srs-loadgen",
    "srs-studies",
    "srs-plots",
    "srs-recorder",
    "srs-view",
    "srs-schema",
];

/// Crates a library must not reach (exact names: `iceoryx2-bb-*` is not `iceoryx2`).
const FORBIDDEN: [&str; 6] = [
    "iceoryx2",
    "srs-runtime",
    "clap",
    "zenoh",
    "serialport",
    "socket2",
];

/// The crate names in the normal dependency tree of `package` (itself included).
fn normal_tree(package: &str) -> Vec<String> {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR")).join("../Cargo.toml");
    let out = Command::new(env!("CARGO"))
        .args(["tree", "--offline", "-e", "normal", "--prefix", "none"])
        .arg("--manifest-path")
        .arg(&manifest)
        .args(["-p", package])
        .output()
        .expect("running cargo tree");
    assert!(
        out.status.success(),
        "cargo tree -p {package} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .expect("cargo tree prints UTF-8")
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(str::to_owned))
        .collect()
}

#[test]
fn libraries_do_not_depend_on_ipc_cli_or_io_crates() {
    let mut offences = Vec::new();
    for lib in LIBRARIES {
        let tree = normal_tree(lib);
        assert!(
            tree.iter().any(|c| c == lib),
            "cargo tree -p {lib} does not list {lib}: {tree:?}"
        );
        for bad in FORBIDDEN {
            if tree.iter().any(|c| c == bad) {
                offences.push(format!(
                    "{lib} depends on {bad} (see `cargo tree -e normal -p {lib} -i {bad}`)"
                ));
            }
        }
    }
    assert!(
        offences.is_empty(),
        "libraries that must not do IPC:\n  {}",
        offences.join("\n  ")
    );
}
