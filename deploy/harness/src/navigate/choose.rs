//! Which implementation serves a role for one run: `srs navigate --tracker python` runs the
//! pipeline's `[role.alternatives.python]` of the tracker from the start.

use srs_supervisor::Pipeline;

/// Why a role cannot be run by the implementation asked for.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ChooseError {
    #[error("pipeline {pipeline:?} has no role {role:?}")]
    NoRole { pipeline: String, role: String },
    #[error(
        "pipeline {pipeline:?}: role {role:?} has no implementation {implementation:?}; it can run {known}"
    )]
    NoImplementation {
        pipeline: String,
        role: String,
        implementation: String,
        known: String,
    },
}

/// Makes `implementation` (the role's own or one of its alternatives) serve `role`; the one it
/// replaces stays an alternative, so `srs swap` can go back to it.
pub fn choose_implementation(
    pipeline: &mut Pipeline,
    role: &str,
    implementation: &str,
) -> Result<(), ChooseError> {
    let name = pipeline.name.clone();
    let spec = pipeline
        .roles
        .iter_mut()
        .find(|r| r.name == role)
        .ok_or_else(|| ChooseError::NoRole {
            pipeline: name.clone(),
            role: role.to_owned(),
        })?;
    let chosen =
        spec.with_implementation(implementation)
            .ok_or_else(|| ChooseError::NoImplementation {
                pipeline: name,
                role: role.to_owned(),
                implementation: implementation.to_owned(),
                known: spec.implementations().join(", "),
            })?;
    *spec = chosen;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped() -> Pipeline {
        Pipeline::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../pipelines/navigate.toml").as_ref())
            .unwrap()
    }

    #[test]
    fn the_python_tracker_replaces_the_rust_one_which_stays_swappable() {
        let mut p = shipped();
        choose_implementation(&mut p, "tracker", "python").unwrap();
        let t = p.role("tracker").unwrap();
        assert_eq!(t.implementation(), "python");
        assert!(
            t.binary.ends_with("clients/python/srs-py-role"),
            "{}",
            t.binary
        );
        assert!(
            t.args.iter().any(|a| a == "{tracker_config}"),
            "{:?}",
            t.args
        );
        assert_eq!(t.implementations(), ["python", "waypoint"]);
        // Its own implementation is no change.
        let before = p.clone();
        choose_implementation(&mut p, "tracker", "python").unwrap();
        assert_eq!(p, before);
    }

    #[test]
    fn an_unknown_role_or_implementation_is_named() {
        let mut p = shipped();
        assert_eq!(
            choose_implementation(&mut p, "tracker", "matlab")
                .unwrap_err()
                .to_string(),
            "pipeline \"navigate\": role \"tracker\" has no implementation \"matlab\"; it can run \
             waypoint, python"
        );
        assert_eq!(
            choose_implementation(&mut p, "estimator", "python")
                .unwrap_err()
                .to_string(),
            "pipeline \"navigate\" has no role \"estimator\""
        );
        assert_eq!(p, shipped());
    }
}
