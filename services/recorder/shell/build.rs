//! Sets `SRS_GIT_REVISION` for the provenance record: `git rev-parse --short HEAD` of the
//! checkout this is built from, with `-dirty` when tracked files differ from it, or `unknown`
//! outside a git checkout (or without git). Never fails the build.

use std::path::Path;
use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git")
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_owned())
}

fn main() {
    let rev = git(&["rev-parse", "--short", "HEAD"]).filter(|r| !r.is_empty());
    let revision = match rev {
        Some(r) => {
            let dirty = git(&["status", "--porcelain", "--untracked-files=no"])
                .is_some_and(|s| !s.is_empty());
            if dirty { format!("{r}-dirty") } else { r }
        }
        None => "unknown".to_owned(),
    };
    println!("cargo:rustc-env=SRS_GIT_REVISION={revision}");
    // Run again when HEAD moves or the index changes (a commit, a checkout, an add); an edit
    // not yet added shows as -dirty from the next of those on.
    for dir in ["--git-dir", "--git-common-dir"] {
        if let Some(d) = git(&["rev-parse", dir]) {
            let d = Path::new(env!("CARGO_MANIFEST_DIR")).join(d);
            for f in ["HEAD", "index", "logs/HEAD", "packed-refs"] {
                let p = d.join(f);
                if p.exists() {
                    println!("cargo:rerun-if-changed={}", p.display());
                }
            }
        }
    }
    println!("cargo:rerun-if-changed=build.rs");
}
