//! Obstacle fields of the fig7 study (paper §5, Fig. 7-8): k of the grid slots, chosen uniformly at
//! random with a seeded RNG, and the JSON file form `{"instances":[{"count":k,"centers":[[x,y],..]}]}`.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::{MAX_OBSTACLES, Obstacle, ObstacleGrid, Obstacles, Scenario, ScenarioError, invalid};

/// One obstacle field of the study: `count` obstacles at `centers` (the grid diameter applies).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldInstance {
    pub count: usize,
    pub centers: Vec<[f64; 2]>,
}

impl FieldInstance {
    /// The field's obstacles with diameter `diameter`.
    pub fn obstacles(&self, diameter: f64) -> Vec<Obstacle> {
        self.centers
            .iter()
            .map(|&center| Obstacle { center, diameter })
            .collect()
    }
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct FieldsFile {
    instances: Vec<FieldInstance>,
}

/// The slot centres of field (`seed`, `k`, `trial`): k distinct slots uniformly at random, in slot
/// order. The RNG is seeded from the triple, so any one field can be regenerated on its own.
pub fn fig7_field(
    grid: &ObstacleGrid,
    seed: u64,
    k: usize,
    trial: usize,
) -> Result<FieldInstance, ScenarioError> {
    let slots = grid.slots();
    if k > slots.len() {
        return Err(invalid(
            "study.counts",
            format!("count {k} exceeds the {} grid slots", slots.len()),
        ));
    }
    let mut key = [0u8; 32];
    key[..8].copy_from_slice(&seed.to_le_bytes());
    key[8..16].copy_from_slice(&(k as u64).to_le_bytes());
    key[16..24].copy_from_slice(&(trial as u64).to_le_bytes());
    key[24..].copy_from_slice(b"srs-fig7");
    let mut rng = ChaCha8Rng::from_seed(key);
    let mut chosen = rand::seq::index::sample(&mut rng, slots.len(), k).into_vec();
    chosen.sort_unstable();
    Ok(FieldInstance {
        count: k,
        centers: chosen.into_iter().map(|i| slots[i]).collect(),
    })
}

/// All fields of the scenario's `[study]`: counts lo..=hi, `trials_per_count` each, in that order.
pub fn fig7_fields(scenario: &Scenario) -> Result<Vec<FieldInstance>, ScenarioError> {
    let study = scenario
        .study
        .as_ref()
        .ok_or_else(|| invalid("study", "missing"))?;
    let grid = match &scenario.obstacles {
        Some(Obstacles::Grid(g)) => g,
        _ => return Err(invalid("obstacles", "the study needs an [obstacles] grid")),
    };
    let mut out = Vec::new();
    for k in study.counts.0..=study.counts.1 {
        for trial in 0..study.trials_per_count {
            out.push(fig7_field(grid, study.seed, k, trial)?);
        }
    }
    Ok(out)
}

/// Parse and validate a JSON fields file.
pub fn fields_from_json(text: &str) -> Result<Vec<FieldInstance>, ScenarioError> {
    let file: FieldsFile =
        serde_json::from_str(text).map_err(|e| ScenarioError::Parse(e.to_string()))?;
    for (i, inst) in file.instances.iter().enumerate() {
        if inst.centers.len() != inst.count {
            return Err(invalid(
                format!("instances[{i}].count"),
                format!(
                    "is {} but {} centers are given",
                    inst.count,
                    inst.centers.len()
                ),
            ));
        }
        if inst.count > MAX_OBSTACLES {
            return Err(invalid(
                format!("instances[{i}].centers"),
                format!("at most {MAX_OBSTACLES} obstacles, got {}", inst.count),
            ));
        }
        for (j, c) in inst.centers.iter().enumerate() {
            if !c[0].is_finite() || !c[1].is_finite() {
                return Err(invalid(
                    format!("instances[{i}].centers[{j}]"),
                    format!("must be finite, got {c:?}"),
                ));
            }
        }
    }
    Ok(file.instances)
}

/// Serialise fields to the JSON file form read by [`fields_from_json`].
pub fn fields_to_json(fields: &[FieldInstance]) -> String {
    #[derive(Serialize)]
    struct Out<'a> {
        instances: &'a [FieldInstance],
    }
    serde_json::to_string(&Out { instances: fields }).unwrap_or_default()
}
