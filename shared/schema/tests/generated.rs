//! The generated files under `clients/` equal a fresh generation, and the two other
//! implementations of the layouts — a C compiler's and CPython's ctypes — place every field where
//! Rust does.
//!
//! After a change of the payloads: `SRS_SCHEMA_UPDATE=1 cargo test -p srs-schema --test generated`
//! rewrites the files (then commit them).

use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn generated() -> [(&'static str, String); 3] {
    [
        ("clients/schema/srs-schema.json", srs_schema::json_text()),
        (
            "clients/python/srs_station/msgs.py",
            srs_schema::python_module(),
        ),
        ("clients/c/srs_msgs.h", srs_schema::c_header()),
    ]
}

#[test]
fn committed_files_equal_a_fresh_generation() {
    let update = std::env::var_os("SRS_SCHEMA_UPDATE").is_some_and(|v| v == "1");
    let mut stale = Vec::new();
    for (rel, text) in generated() {
        let path = repo().join(rel);
        let committed = std::fs::read_to_string(&path).unwrap_or_default();
        if committed != text {
            if update {
                std::fs::create_dir_all(path.parent().unwrap()).unwrap();
                std::fs::write(&path, &text).unwrap();
            } else {
                stale.push(rel);
            }
        }
    }
    assert!(
        stale.is_empty(),
        "generated files differ from a fresh generation: {stale:?}; regenerate with \
         `SRS_SCHEMA_UPDATE=1 cargo test -p srs-schema --test generated` and commit them"
    );
}

/// A new, owner-only directory in the temp dir: created here (never one found there, which
/// could be a symlink someone planted at a guessable name).
fn scratch(tag: &str) -> PathBuf {
    use std::os::unix::fs::DirBuilderExt;
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    let d = std::env::temp_dir().join(format!("srs-schema-{tag}-{}-{nanos}", std::process::id()));
    std::fs::DirBuilder::new()
        .mode(0o700)
        .create(&d)
        .unwrap_or_else(|e| panic!("creating {}: {e}", d.display()));
    d
}

/// gcc evaluates every `_Static_assert` of the header: size, alignment and each offset.
#[test]
fn the_c_header_compiles_with_its_assertions() {
    let dir = scratch("c");
    std::fs::write(dir.join("srs_msgs.h"), srs_schema::c_header()).unwrap();
    std::fs::write(
        dir.join("main.c"),
        "#include \"srs_msgs.h\"\n#include <stdio.h>\nint main(void) {\n  \
         printf(\"%zu %zu\\n\", sizeof(srs_SnakeState), offsetof(srs_SnakeState, amp_neg));\n  \
         return 0;\n}\n",
    )
    .unwrap();
    let out = Command::new("cc")
        .args([
            "-std=c11",
            "-Wall",
            "-Wextra",
            "-pedantic",
            "-Werror",
            "main.c",
            "-o",
            "main",
        ])
        .current_dir(&dir)
        .output()
        .expect("running cc");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let run = Command::new(dir.join("main")).output().unwrap();
    let l = srs_msgs::layout::layout_of::<srs_msgs::SnakeState>();
    let amp_neg = l
        .fields
        .iter()
        .find(|f| f.name == "amp_neg")
        .unwrap()
        .offset;
    assert_eq!(
        String::from_utf8_lossy(&run.stdout).trim(),
        format!("{} {amp_neg}", l.size)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

const DUMP: &str = r#"
import ctypes, importlib.util, json, sys
spec = importlib.util.spec_from_file_location("msgs", sys.argv[1])
m = importlib.util.module_from_spec(spec)
try:
    spec.loader.exec_module(m)
except ImportError as e:
    print(json.dumps({"import_error": str(e)}))
    sys.exit(0)
out = {}
for cls in m.LAYOUTS:
    out[cls.__name__] = {
        "type_name": cls.type_name(), "size": ctypes.sizeof(cls), "align": ctypes.alignment(cls),
        "fields": [[n, getattr(cls, n).offset, getattr(cls, n).size] for n, _ in cls._fields_],
    }
out["topics"] = {k: [v.payload.__name__, m.service_name(k, 7), m.event_name(k, 7), list(v.qos)]
                 for k, v in m.TOPICS.items()}
print(json.dumps(out))
"#;

fn python_dump(module: &Path) -> serde_json::Value {
    let out = Command::new("python3")
        .args(["-c", DUMP])
        .arg(module)
        .output()
        .expect("running python3");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// ctypes computes the layout itself from `_fields_`; it must put every field where Rust does,
/// and recompute the same fingerprint at import.
#[test]
fn python_ctypes_agrees_with_rust() {
    let dir = scratch("py");
    let module = dir.join("msgs.py");
    std::fs::write(&module, srs_schema::python_module()).unwrap();
    let v = python_dump(&module);
    assert!(v.get("import_error").is_none(), "{v}");
    for s in srs_schema::all_structs() {
        let py = &v[s.rust_name];
        assert_eq!(py["type_name"], s.type_name().as_str(), "{}", s.rust_name);
        assert_eq!(py["size"], s.size, "{}", s.rust_name);
        assert_eq!(py["align"], s.align, "{}", s.rust_name);
        let fields: Vec<(String, usize, usize)> =
            serde_json::from_value(py["fields"].clone()).unwrap();
        let rust: Vec<(String, usize, usize)> = s
            .fields
            .iter()
            .map(|f| (f.name.to_owned(), f.offset, f.size))
            .collect();
        assert_eq!(fields, rust, "{}", s.rust_name);
    }
    for t in srs_msgs::Topic::ALL {
        let q = t.qos();
        assert_eq!(
            v["topics"][t.as_str()],
            serde_json::json!([
                srs_schema::payload_of(t).rust_name,
                t.service_name(7),
                t.event_name(7),
                [
                    q.max_publishers,
                    q.max_subscribers,
                    q.max_nodes,
                    q.subscriber_buffer,
                    q.tap_buffer,
                    q.history
                ]
            ]),
            "{t}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A hand edit that moves a field (same size, same name) is refused when the module is imported.
#[test]
fn a_hand_reordered_python_layout_is_refused_at_import() {
    let dir = scratch("py-edit");
    let module = dir.join("msgs.py");
    let text = srs_schema::python_module();
    let a = "        (\"speed\", ctypes.c_double),\n        (\"gait_phase\", ctypes.c_double),\n";
    let b = "        (\"gait_phase\", ctypes.c_double),\n        (\"speed\", ctypes.c_double),\n";
    assert!(
        text.contains(a),
        "SnakeState's fields moved: update this test"
    );
    std::fs::write(&module, text.replacen(a, b, 1)).unwrap();
    let v = python_dump(&module);
    let err = v["import_error"].as_str().unwrap_or_default();
    assert!(
        err.starts_with("SnakeState: its ctypes layout gives"),
        "{v}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
