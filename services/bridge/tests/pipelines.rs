//! The shipped pipelines: a bridge only where a pipeline lists one, so a single station
//! (sim.toml, navigate.toml) runs exactly as before, and the bridged ones load.

use srs_supervisor::Pipeline;

fn load(name: &str) -> Pipeline {
    let p = format!(
        "{}/../../deploy/pipelines/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    Pipeline::load(std::path::Path::new(&p)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

#[test]
fn the_bridge_is_off_unless_listed() {
    for name in ["sim.toml", "navigate.toml", "radio-fil.toml"] {
        let p = load(name);
        assert!(
            p.roles.iter().all(|r| r.binary != "srs-bridge"),
            "{name} runs a bridge"
        );
    }
    for name in ["station.toml", "fleet-monitor.toml"] {
        let p = load(name);
        let b = p
            .role("bridge")
            .unwrap_or_else(|| panic!("{name}: no bridge role"));
        assert_eq!(b.binary, "srs-bridge");
        let cfg = p.base_dir.join(b.config.as_ref().expect("a bridge config"));
        assert!(cfg.is_file(), "{name}: {} missing", cfg.display());
        // Nothing waits for the bridge: a network outage must not hold up the snake's roles.
        assert!(
            p.roles
                .iter()
                .all(|r| !r.depends_on.iter().any(|d| d == "bridge")),
            "{name}: a role depends on the bridge"
        );
        assert!(!p.safe_stop().contains(&"bridge".to_owned()));
    }
}
