//! The controller role (docs/architecture.md#roles-and-data-flow): snake state and steering in,
//! gait commands out. Two laws serve it, chosen by the pipeline file: the ILC of paper §4 (Eq. 5,
//! learning once per gait period) and the appendix's PID baseline (tracking a sinusoid at the
//! control rate).
//!
//! Warm restart (docs/run-state.md): a restarted ILC resumes from its predecessor's last command
//! ([`Resume`]), read back from the command topic's history or from the [`Checkpoint`] the
//! predecessor saved before each command.
//!
//! Pure: the binaries `srs-ilc` and `srs-pid` (package srs-controller-shell, `shell/`) wire it to iceoryx2 and the runtime's checkpoint.

use serde::{Deserialize, Serialize};
use srs_control::ilc::{Ilc, IlcConfig, IlcError, IlcStage, IlcState};
use srs_control::pid::{PidError, PidGains, SinusoidPid};
use srs_msgs::{ControllerKind, GaitCommand, MAX_MODULES, SnakeState, Steering, TrackStatus};
use std::path::Path;

/// Gait settings shared by both laws (`[gait]` in the config file).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GaitConfig {
    /// Hz
    pub frequency: f64,
    /// rad between neighbouring modules
    pub phase_delay: f64,
    pub modules: usize,
    /// Steering offset used until a tracker sends one.
    pub phi: f64,
    /// Run the gait from the start (false: wait for steering).
    pub enable: bool,
    /// Commands per second (the link's dead man needs one every 250 ms).
    pub command_rate: f64,
    /// Stop the gait when the tracker reports done or failed.
    pub stop_when_done: bool,
}

impl Default for GaitConfig {
    fn default() -> Self {
        Self {
            frequency: 1.5,
            phase_delay: core::f64::consts::FRAC_PI_2,
            modules: 4,
            phi: 0.0,
            enable: true,
            command_rate: 30.0,
            stop_when_done: true,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IlcSection {
    pub gain: f32,
    pub open_loop_periods: f32,
    pub initial_duty: f32,
    /// Fixed straight amplitude, rad (default: the smallest one observed).
    pub desired: Option<f32>,
}

impl Default for IlcSection {
    fn default() -> Self {
        Self {
            gain: 0.3,
            open_loop_periods: 1.5,
            initial_duty: 1.0,
            desired: None,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainsToml {
    pub kp: f32,
    pub ki: f32,
    pub kd: f32,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PidSection {
    /// Reference amplitude, rad.
    pub amplitude: f32,
    /// One set for every module, or one per module head to tail.
    pub gains: Vec<GainsToml>,
}

impl Default for PidSection {
    fn default() -> Self {
        Self {
            amplitude: 0.7,
            gains: vec![GainsToml {
                kp: 2.0,
                ki: 2.0,
                kd: 0.02,
            }],
        }
    }
}

/// The controller config file.
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    pub gait: GaitConfig,
    pub ilc: IlcSection,
    pub pid: PidSection,
}

#[derive(Debug, thiserror::Error)]
pub enum ControllerError {
    #[error("controller config {path}: {message}")]
    Config { path: String, message: String },
    /// The config file is unreadable or over the size limit (refused before parsing).
    #[error(transparent)]
    Read(#[from] srs_msgs::files::ReadError),
    #[error("gait.{field}: {message}")]
    Gait {
        field: &'static str,
        message: String,
    },
    #[error("{0}")]
    Ilc(IlcError),
    #[error("{0}")]
    Pid(PidError),
    #[error("snake state seq {seq}: {n} modules, the controller drives {expected}")]
    Modules { seq: u64, n: usize, expected: usize },
}

impl ControllerConfig {
    pub fn load(path: &Path) -> Result<Self, ControllerError> {
        let err = |message: String| ControllerError::Config {
            path: path.display().to_string(),
            message,
        };
        let text = srs_msgs::files::read_input(path, "controller config")?;
        let cfg: Self = toml::from_str(&text).map_err(|e| err(e.to_string()))?;
        cfg.validate()?;
        Ok(cfg)
    }

    pub fn validate(&self) -> Result<(), ControllerError> {
        let g = &self.gait;
        let bad = |field, message: String| Err(ControllerError::Gait { field, message });
        if !(g.frequency.is_finite() && g.frequency > 0.0 && g.frequency <= 10.0) {
            return bad("frequency", format!("{} Hz outside (0, 10]", g.frequency));
        }
        if !g.phase_delay.is_finite() {
            return bad("phase_delay", format!("{} is not finite", g.phase_delay));
        }
        if g.modules == 0 || g.modules > MAX_MODULES {
            return bad(
                "modules",
                format!("{} outside 1..={MAX_MODULES}", g.modules),
            );
        }
        if !(g.phi.is_finite() && g.phi.abs() <= 1.0) {
            return bad("phi", format!("{} outside [-1, 1]", g.phi));
        }
        // Slower than 4 Hz starves the link's 250 ms dead man.
        if !(g.command_rate.is_finite() && (4.0..=1000.0).contains(&g.command_rate)) {
            return bad(
                "command_rate",
                format!("{} Hz outside [4, 1000]", g.command_rate),
            );
        }
        Ok(())
    }

    pub fn ilc_config(&self) -> IlcConfig {
        IlcConfig {
            modules: self.gait.modules,
            gain: self.ilc.gain,
            open_loop_periods: self.ilc.open_loop_periods,
            initial_duty: self.ilc.initial_duty,
            fixed_desired: self.ilc.desired,
        }
    }
}

enum Law {
    Ilc(Ilc),
    Pid {
        pid: SinusoidPid,
        duty_pos: [f32; MAX_MODULES],
        duty_neg: [f32; MAX_MODULES],
        last_t: Option<u64>,
    },
}

/// The controller state machine of one snake.
pub struct Controller {
    gait: GaitConfig,
    law: Law,
    phi: f64,
    enabled: bool,
    last_period: u32,
    /// After a resume: the first period seen may already be learned from, or cut by the
    /// restart, so it only sets `last_period`.
    skip_period: bool,
    /// origin_ns of the newest input, carried into the command (end-to-end latency).
    origin_ns: u64,
}

/// Steering offsets the ILC's amplitude targets are defined for (paper §5.3).
const PHI_LIMIT: f64 = 0.3;

impl Controller {
    pub fn ilc(cfg: &ControllerConfig) -> Result<Self, ControllerError> {
        cfg.validate()?;
        let ilc = Ilc::new(cfg.ilc_config()).map_err(ControllerError::Ilc)?;
        Ok(Self::with_law(cfg, Law::Ilc(ilc)))
    }

    pub fn pid(cfg: &ControllerConfig) -> Result<Self, ControllerError> {
        cfg.validate()?;
        let gains: Vec<PidGains> = cfg
            .pid
            .gains
            .iter()
            .map(|g| PidGains {
                kp: g.kp,
                ki: g.ki,
                kd: g.kd,
            })
            .collect();
        let pid = SinusoidPid::new(cfg.gait.modules, cfg.pid.amplitude, &gains)
            .map_err(ControllerError::Pid)?;
        Ok(Self::with_law(
            cfg,
            Law::Pid {
                pid,
                duty_pos: [0.5; MAX_MODULES],
                duty_neg: [0.5; MAX_MODULES],
                last_t: None,
            },
        ))
    }

    fn with_law(cfg: &ControllerConfig, law: Law) -> Self {
        Self {
            gait: cfg.gait,
            law,
            phi: cfg.gait.phi,
            enabled: cfg.gait.enable,
            last_period: 0,
            skip_period: false,
            origin_ns: 0,
        }
    }

    /// An ILC that continues from `resume` (warm restart): same duties, iteration, straight
    /// amplitude, steering offset and gait enable; no open loop, no new observation.
    pub fn ilc_resumed(cfg: &ControllerConfig, resume: &Resume) -> Result<Self, ControllerError> {
        cfg.validate()?;
        let ilc = Ilc::resume(cfg.ilc_config(), resume.ilc).map_err(ControllerError::Ilc)?;
        let mut c = Self::with_law(cfg, Law::Ilc(ilc));
        c.phi = resume.phi.clamp(-PHI_LIMIT, PHI_LIMIT);
        c.enabled = resume.enabled;
        c.skip_period = true;
        Ok(c)
    }

    /// The learned state, for the ILC only.
    pub fn ilc_state(&self) -> Option<IlcState> {
        match &self.law {
            Law::Ilc(i) => Some(i.state()),
            Law::Pid { .. } => None,
        }
    }

    pub fn ilc_stage(&self) -> Option<IlcStage> {
        match &self.law {
            Law::Ilc(i) => Some(i.stage()),
            Law::Pid { .. } => None,
        }
    }

    /// Whether a command should go out right away (the PID acts on every sample).
    pub fn acts_per_sample(&self) -> bool {
        matches!(self.law, Law::Pid { .. })
    }

    pub fn on_state(&mut self, s: &SnakeState) -> Result<(), ControllerError> {
        let n = s.n_modules as usize;
        if n != self.gait.modules {
            return Err(ControllerError::Modules {
                seq: s.header.seq,
                n,
                expected: self.gait.modules,
            });
        }
        self.origin_ns = s.header.origin_ns;
        match &mut self.law {
            Law::Ilc(ilc) => {
                // A stopped gait has no amplitudes to learn from. A count below the last one is
                // a restarted sensing counting afresh: its periods are new, not old ones again.
                if self.enabled && s.amplitudes_valid != 0 && s.period != self.last_period {
                    self.last_period = s.period;
                    if std::mem::take(&mut self.skip_period) {
                        return Ok(());
                    }
                    let to32 = |a: &[f64]| {
                        let mut o = [0f32; MAX_MODULES];
                        for (d, v) in o.iter_mut().zip(a) {
                            *d = *v as f32;
                        }
                        o
                    };
                    let (ap, an) = (to32(&s.amp_pos[..n]), to32(&s.amp_neg[..n]));
                    ilc.on_period(s.period, &ap[..n], &an[..n], self.phi as f32)
                        .map_err(ControllerError::Ilc)?;
                }
            }
            Law::Pid {
                pid,
                duty_pos,
                duty_neg,
                last_t,
            } => {
                let dt = last_t.map_or(1.0 / 60.0, |t| {
                    (s.header.stamp_ns.saturating_sub(t) as f64 * 1e-9).clamp(1e-4, 0.1)
                });
                *last_t = Some(s.header.stamp_ns);
                let mut angles = [0f32; MAX_MODULES];
                for (d, v) in angles.iter_mut().zip(&s.angle[..n]) {
                    *d = *v as f32;
                }
                pid.update(
                    s.gait_phase as f32,
                    self.gait.phase_delay as f32,
                    &angles[..n],
                    dt as f32,
                    duty_pos,
                    duty_neg,
                );
            }
        }
        Ok(())
    }

    pub fn on_steering(&mut self, s: &Steering) {
        if s.phi.is_finite() {
            self.phi = s.phi.clamp(-PHI_LIMIT, PHI_LIMIT);
        }
        match TrackStatus::from_u8(s.status) {
            TrackStatus::Tracking => self.enabled = true,
            TrackStatus::Done | TrackStatus::Failed if self.gait.stop_when_done => {
                self.enabled = false
            }
            _ => {}
        }
    }

    /// The command to send now.
    pub fn command(&self, snake: u16) -> GaitCommand {
        let n = self.gait.modules;
        let mut c = GaitCommand::new(snake, n).unwrap_or_default();
        c.header.origin_ns = self.origin_ns;
        c.frequency = self.gait.frequency;
        c.phase_delay = self.gait.phase_delay;
        c.enable = u8::from(self.enabled);
        match &self.law {
            Law::Ilc(ilc) => {
                c.controller = ControllerKind::Ilc as u8;
                c.phi = self.phi;
                let st = ilc.state();
                c.iteration = st.iteration;
                let (dp, dn) = ilc.desired(self.phi as f32);
                for i in 0..n {
                    c.duty_pos[i] = st.duty_pos[i] as f64;
                    c.duty_neg[i] = st.duty_neg[i] as f64;
                    c.desired_pos[i] = dp as f64;
                    c.desired_neg[i] = dn as f64;
                }
            }
            Law::Pid {
                pid,
                duty_pos,
                duty_neg,
                ..
            } => {
                c.controller = ControllerKind::Pid as u8;
                // The PID shapes the wave itself; an offset would bias its reference.
                c.phi = 0.0;
                for i in 0..n {
                    c.duty_pos[i] = duty_pos[i] as f64;
                    c.duty_neg[i] = duty_neg[i] as f64;
                    c.desired_pos[i] = pid.amplitude as f64;
                    c.desired_neg[i] = pid.amplitude as f64;
                }
            }
        }
        c
    }
}

/// What a restarted ILC continues from: its predecessor's last command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Resume {
    pub ilc: IlcState,
    /// Steering offset and gait enable of that command, held until the tracker's next steering
    /// so the gait neither stops nor swings back to the configured offset meanwhile.
    pub phi: f64,
    pub enabled: bool,
    /// Its header seq: the new publisher numbers on from there.
    pub seq: u64,
}

/// Why a predecessor's command or checkpoint is not resumed from (the controller then starts
/// fresh).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ResumeError {
    #[error("not a checkpoint of this format: {0}")]
    Format(String),
    #[error("version {0}; this build reads version {CHECKPOINT_VERSION}")]
    Version(String),
    #[error("role {0:?}; this process is {CHECKPOINT_ROLE:?}")]
    Role(String),
    #[error("config {got}; this controller runs {expected}")]
    Config { got: ConfigId, expected: ConfigId },
    /// Older than what the live predecessor sent on the command topic.
    #[error("{field} {got} is behind {field} {seen} of the last command on the topic")]
    Behind {
        field: &'static str,
        got: u64,
        seen: u64,
    },
    #[error("it came from controller kind {0}, not the ILC")]
    Kind(u8),
    #[error("it is for snake {got}; this controller drives snake {expected}")]
    Snake { got: u16, expected: u16 },
    #[error("it has {got} modules; this controller drives {expected}")]
    Modules { got: usize, expected: usize },
    #[error("nothing was learned yet (iteration 0)")]
    NothingLearned,
    #[error("{field}[{module}] is {value}: {why}")]
    Value {
        field: &'static str,
        module: usize,
        value: f64,
        why: &'static str,
    },
    #[error("checkpoint lists of {0} differ in length")]
    Lengths(&'static str),
}

impl Resume {
    /// The state of an ILC command of this snake and module count; anything else, and any value
    /// the ILC could not have sent, is refused.
    pub fn from_command(c: &GaitCommand, snake: u16, modules: usize) -> Result<Self, ResumeError> {
        if c.controller != ControllerKind::Ilc as u8 {
            return Err(ResumeError::Kind(c.controller));
        }
        if c.header.snake != snake {
            return Err(ResumeError::Snake {
                got: c.header.snake,
                expected: snake,
            });
        }
        let n = usize::from(c.n_modules);
        if n != modules || n == 0 || n > MAX_MODULES {
            return Err(ResumeError::Modules {
                got: n,
                expected: modules,
            });
        }
        if c.iteration == 0 {
            return Err(ResumeError::NothingLearned);
        }
        let bad = |field, module, value, why| {
            Err(ResumeError::Value {
                field,
                module,
                value,
                why,
            })
        };
        if !c.phi.is_finite() {
            return bad("phi", 0, c.phi, "not finite");
        }
        if c.phi.abs() > PHI_LIMIT {
            return bad("phi", 0, c.phi, "outside the ILC's [-0.3, 0.3]");
        }
        let mut st = IlcState {
            duty_pos: [0.0; MAX_MODULES],
            duty_neg: [0.0; MAX_MODULES],
            base_desired: 0.0,
            iteration: c.iteration,
        };
        let mut base = 0f64;
        for i in 0..n {
            for (field, v) in [("duty_pos", c.duty_pos[i]), ("duty_neg", c.duty_neg[i])] {
                if !(0.0..=1.0).contains(&v) {
                    return bad(field, i, v, "outside [0, 1]");
                }
            }
            for (field, v) in [
                ("desired_pos", c.desired_pos[i]),
                ("desired_neg", c.desired_neg[i]),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    return bad(field, i, v, "not a learned amplitude (finite, > 0)");
                }
                // The large side of the steering interpolation is the straight amplitude.
                base = base.max(v);
            }
            st.duty_pos[i] = c.duty_pos[i] as f32;
            st.duty_neg[i] = c.duty_neg[i] as f32;
        }
        st.base_desired = base as f32;
        Ok(Self {
            ilc: st,
            phi: c.phi,
            enabled: c.enable != 0,
            seq: c.header.seq,
        })
    }
}

/// The format of [`Checkpoint`]; a file of any other version is refused.
pub const CHECKPOINT_VERSION: u32 = 1;
/// The role name in the checkpoint (and its file name, `controller-<snake>`).
pub const CHECKPOINT_ROLE: &str = "controller";

/// Which configuration a controller runs: a checkpoint learned under other gains or another
/// gait is not resumed.
pub use srs_msgs::files::FileId as ConfigId;

/// What a starting controller knows of its run, to check a checkpoint against.
#[derive(Debug, Clone, PartialEq)]
pub struct ResumeContext {
    pub snake: u16,
    pub modules: usize,
    pub config: ConfigId,
    /// The last command on the snake's command topic, if a live predecessor delivered one (it
    /// was not resumed from, or the checkpoint would not be read).
    pub seen: Option<GaitCommand>,
}

/// Why a checkpoint was refused: `checkpoint controller-0: duty_pos[0] is 7.5: outside [0, 1]`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("checkpoint {CHECKPOINT_ROLE}-{snake}: {why}")]
pub struct CheckpointError {
    /// The snake of the process that refused it.
    pub snake: u16,
    pub why: ResumeError,
}

/// The ILC's checkpoint: its last command, saved before each send, and whose it is. The command
/// topic's history dies with its publisher, so this is what a controller restarted after a
/// crash reads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Checkpoint {
    pub version: u32,
    pub role: String,
    pub config: ConfigId,
    pub snake: u16,
    pub seq: u64,
    pub controller: u8,
    pub iteration: u32,
    pub enable: bool,
    #[serde(deserialize_with = "f64_or_nan")]
    pub phi: f64,
    #[serde(deserialize_with = "f64s_or_nan")]
    pub duty_pos: Vec<f64>,
    #[serde(deserialize_with = "f64s_or_nan")]
    pub duty_neg: Vec<f64>,
    #[serde(deserialize_with = "f64s_or_nan")]
    pub desired_pos: Vec<f64>,
    #[serde(deserialize_with = "f64s_or_nan")]
    pub desired_neg: Vec<f64>,
}

/// serde_json writes a non-finite number as null: it is read back as NaN, for the validation to
/// name the field.
fn f64_or_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// [`f64_or_nan`] for each number of a list.
fn f64s_or_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
    let v = Vec::<Option<f64>>::deserialize(d)?;
    Ok(v.into_iter().map(|x| x.unwrap_or(f64::NAN)).collect())
}

/// The checkpoint in `value` (the JSON the runtime's checkpoint file holds) and what to resume
/// from it, by the rules of [`Checkpoint::resume`].
pub fn decode_checkpoint(
    value: serde_json::Value,
    ctx: &ResumeContext,
) -> Result<Resume, CheckpointError> {
    let refused = |why| CheckpointError {
        snake: ctx.snake,
        why,
    };
    srs_msgs::files::check_version(&value, CHECKPOINT_VERSION)
        .map_err(|v| refused(ResumeError::Version(v.found)))?;
    let c: Checkpoint =
        serde_json::from_value(value).map_err(|e| refused(ResumeError::Format(e.to_string())))?;
    c.resume(ctx)
}

impl Checkpoint {
    /// The checkpoint of command `c`, sent under `config`.
    pub fn of_command(c: &GaitCommand, config: &ConfigId) -> Self {
        let n = usize::from(c.n_modules).min(MAX_MODULES);
        Self {
            version: CHECKPOINT_VERSION,
            role: CHECKPOINT_ROLE.to_owned(),
            config: config.clone(),
            snake: c.header.snake,
            seq: c.header.seq,
            controller: c.controller,
            iteration: c.iteration,
            enable: c.enable != 0,
            phi: c.phi,
            duty_pos: c.duty_pos[..n].to_vec(),
            duty_neg: c.duty_neg[..n].to_vec(),
            desired_pos: c.desired_pos[..n].to_vec(),
            desired_neg: c.desired_neg[..n].to_vec(),
        }
    }

    /// What to resume from: a checkpoint of this version, role and config, not behind the last
    /// command seen on the topic (iteration and seq), whose command passes
    /// [`Resume::from_command`].
    pub fn resume(&self, ctx: &ResumeContext) -> Result<Resume, CheckpointError> {
        self.check(ctx).map_err(|why| CheckpointError {
            snake: ctx.snake,
            why,
        })
    }

    fn check(&self, ctx: &ResumeContext) -> Result<Resume, ResumeError> {
        if self.version != CHECKPOINT_VERSION {
            return Err(ResumeError::Version(self.version.to_string()));
        }
        if self.role != CHECKPOINT_ROLE {
            return Err(ResumeError::Role(self.role.clone()));
        }
        if self.config != ctx.config {
            return Err(ResumeError::Config {
                got: self.config.clone(),
                expected: ctx.config.clone(),
            });
        }
        let n = self.duty_pos.len();
        if [&self.duty_neg, &self.desired_pos, &self.desired_neg]
            .iter()
            .any(|v| v.len() != n)
        {
            return Err(ResumeError::Lengths("duties and desired amplitudes"));
        }
        let mut c = GaitCommand::new(self.snake, n).map_err(|_| ResumeError::Modules {
            got: n,
            expected: ctx.modules,
        })?;
        c.header.seq = self.seq;
        c.controller = self.controller;
        c.iteration = self.iteration;
        c.enable = u8::from(self.enable);
        c.phi = self.phi;
        c.duty_pos[..n].copy_from_slice(&self.duty_pos);
        c.duty_neg[..n].copy_from_slice(&self.duty_neg);
        c.desired_pos[..n].copy_from_slice(&self.desired_pos);
        c.desired_neg[..n].copy_from_slice(&self.desired_neg);
        let r = Resume::from_command(&c, ctx.snake, ctx.modules)?;
        // The checkpoint is saved before each send: it is never behind what went out.
        if let Some(seen) = ctx.seen.filter(|s| s.header.snake == ctx.snake) {
            let behind = |field, got: u64, seen: u64| {
                (got < seen).then_some(ResumeError::Behind { field, got, seen })
            };
            let iteration = (seen.controller == ControllerKind::Ilc as u8)
                .then(|| behind("iteration", self.iteration.into(), seen.iteration.into()))
                .flatten();
            if let Some(e) = iteration.or_else(|| behind("seq", self.seq, seen.header.seq)) {
                return Err(e);
            }
        }
        Ok(r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(period: u32, amp: f64) -> SnakeState {
        let mut s = SnakeState::new(0, 4).unwrap();
        s.period = period;
        s.amplitudes_valid = 1;
        s.amp_pos[..4].fill(amp);
        s.amp_neg[..4].fill(amp);
        s
    }

    #[test]
    fn ilc_learns_once_per_period() {
        let mut c = Controller::ilc(&ControllerConfig::default()).unwrap();
        for p in 1..=3 {
            c.on_state(&state(p, 0.8)).unwrap();
        }
        assert_eq!(c.ilc_stage(), Some(IlcStage::Learning));
        c.on_state(&state(4, 0.9)).unwrap();
        // The same period again (60 Hz state) must not learn twice.
        c.on_state(&state(4, 0.9)).unwrap();
        let cmd = c.command(0);
        assert_eq!(cmd.iteration, 1);
        assert!(
            (cmd.duty_pos[0] - (1.0 - 0.3 * 0.1)).abs() < 1e-6,
            "{}",
            cmd.duty_pos[0]
        );
        assert_eq!(cmd.enable, 1);
        assert_eq!(cmd.controller, ControllerKind::Ilc as u8);
    }

    #[test]
    fn a_restarted_sensing_does_not_stall_the_learning() {
        let mut c = Controller::ilc(&ControllerConfig::default()).unwrap();
        for p in 1..=6 {
            c.on_state(&state(p, 0.8)).unwrap();
        }
        assert_eq!(c.command(0).iteration, 3);
        // Sensing restarted: its count begins again at 1.
        c.on_state(&state(1, 0.8)).unwrap();
        c.on_state(&state(1, 0.8)).unwrap();
        c.on_state(&state(2, 0.8)).unwrap();
        assert_eq!(c.command(0).iteration, 5);
    }

    #[test]
    fn steering_sets_phi_and_done_stops_the_gait() {
        let mut c = Controller::ilc(&ControllerConfig::default()).unwrap();
        let mut s = Steering::default();
        s.phi = 0.9;
        s.status = TrackStatus::Tracking as u8;
        c.on_steering(&s);
        assert_eq!(c.command(0).phi, 0.3);
        s.status = TrackStatus::Done as u8;
        c.on_steering(&s);
        assert_eq!(c.command(0).enable, 0);
    }

    #[test]
    fn bad_config_and_input_are_named() {
        let mut cfg = ControllerConfig::default();
        cfg.gait.command_rate = 1.0;
        let e = Controller::ilc(&cfg).err().unwrap().to_string();
        assert!(e.starts_with("gait.command_rate"), "{e}");
        let mut c = Controller::pid(&ControllerConfig::default()).unwrap();
        let s = SnakeState::new(0, 3).unwrap();
        assert!(matches!(
            c.on_state(&s),
            Err(ControllerError::Modules { .. })
        ));
        let parsed: Result<ControllerConfig, _> = toml::from_str("[gait]\nfrequncy = 1.0");
        assert!(parsed.unwrap_err().to_string().contains("frequncy"));
    }

    /// The learned state of the 4 modules driven (entries past them are unused).
    fn used(s: IlcState) -> (u32, f32, Vec<f32>, Vec<f32>) {
        (
            s.iteration,
            s.base_desired,
            s.duty_pos[..4].to_vec(),
            s.duty_neg[..4].to_vec(),
        )
    }

    /// An ILC that has learned `periods` iterations with steering offset `phi`.
    fn learned(periods: u32, phi: f64) -> (Controller, GaitCommand) {
        let mut c = Controller::ilc(&ControllerConfig::default()).unwrap();
        let mut s = Steering::default();
        s.phi = phi;
        s.status = TrackStatus::Tracking as u8;
        c.on_steering(&s);
        for p in 1..=3 + periods {
            c.on_state(&state(p, 0.8 + 0.01 * f64::from(p))).unwrap();
        }
        let mut cmd = c.command(3);
        cmd.header.seq = 41;
        (c, cmd)
    }

    #[test]
    fn resume_continues_where_the_last_command_left_off() {
        let (before, cmd) = learned(5, -0.2);
        let r = Resume::from_command(&cmd, 3, 4).unwrap();
        assert_eq!(used(r.ilc), used(before.ilc_state().unwrap()));
        assert_eq!((r.seq, r.phi, r.enabled), (41, -0.2, true));
        let mut after = Controller::ilc_resumed(&ControllerConfig::default(), &r).unwrap();
        assert_eq!(after.ilc_stage(), Some(IlcStage::Learning));
        // The same command again: duties, desired amplitudes, offset, iteration.
        let again = after.command(3);
        assert_eq!(
            (
                again.duty_pos,
                again.duty_neg,
                again.desired_pos,
                again.desired_neg
            ),
            (cmd.duty_pos, cmd.duty_neg, cmd.desired_pos, cmd.desired_neg)
        );
        assert_eq!((again.iteration, again.phi, again.enable), (5, -0.2, 1));
        // The first period seen after the restart only sets the count; the next one learns.
        after.on_state(&state(20, 0.9)).unwrap();
        assert_eq!(after.command(3).iteration, 5);
        after.on_state(&state(21, 0.9)).unwrap();
        assert_eq!(after.command(3).iteration, 6);
    }

    #[test]
    fn resume_refuses_what_the_ilc_could_not_have_sent() {
        let (_, cmd) = learned(2, 0.0);
        let refused = |c: GaitCommand| Resume::from_command(&c, 3, 4).unwrap_err();
        let mut c = cmd;
        c.controller = ControllerKind::Pid as u8;
        assert_eq!(refused(c), ResumeError::Kind(2));
        assert!(matches!(
            Resume::from_command(&cmd, 0, 4),
            Err(ResumeError::Snake { got: 3, .. })
        ));
        assert!(matches!(
            Resume::from_command(&cmd, 3, 3),
            Err(ResumeError::Modules { got: 4, .. })
        ));
        let mut c = cmd;
        c.iteration = 0;
        assert_eq!(refused(c), ResumeError::NothingLearned);
        let mut c = cmd;
        c.duty_neg[2] = f64::NAN;
        assert!(refused(c).to_string().starts_with("duty_neg[2] is NaN"));
        let mut c = cmd;
        c.desired_pos[0] = 0.0;
        assert!(matches!(
            refused(c),
            ResumeError::Value {
                field: "desired_pos",
                ..
            }
        ));
        let mut c = cmd;
        c.phi = f64::INFINITY;
        assert!(matches!(
            refused(c),
            ResumeError::Value { field: "phi", .. }
        ));
    }

    fn ctx(snake: u16) -> ResumeContext {
        ResumeContext {
            snake,
            modules: 4,
            config: ConfigId::of_file("ilc.toml", b"[ilc]\ngain = 0.3\n"),
            seen: None,
        }
    }

    /// The JSON of a checkpoint of `cmd` under [`ctx`]'s config.
    fn saved(cmd: &GaitCommand) -> serde_json::Value {
        serde_json::to_value(Checkpoint::of_command(cmd, &ctx(3).config)).unwrap()
    }

    /// The message of refusing checkpoint JSON `v` in [`ctx`]`(3)`.
    fn refused(v: serde_json::Value) -> String {
        decode_checkpoint(v, &ctx(3)).unwrap_err().to_string()
    }

    #[test]
    fn checkpoint_round_trips() {
        let (before, cmd) = learned(4, 0.1);
        let json = serde_json::to_string(&saved(&cmd)).unwrap();
        let r = decode_checkpoint(serde_json::from_str(&json).unwrap(), &ctx(3)).unwrap();
        assert_eq!(used(r.ilc), used(before.ilc_state().unwrap()));
        assert_eq!((r.seq, r.phi), (41, 0.1));
        let cp: Checkpoint = serde_json::from_str(&json).unwrap();
        assert_eq!(
            cp.resume(&ctx(0)).unwrap_err().to_string(),
            "checkpoint controller-0: it is for snake 3; this controller drives snake 0"
        );
        let mut short = cp.clone();
        short.desired_neg.pop();
        assert!(matches!(
            short.resume(&ctx(3)).unwrap_err().why,
            ResumeError::Lengths(_)
        ));
        let mut many = cp.clone();
        for v in [
            &mut many.duty_pos,
            &mut many.duty_neg,
            &mut many.desired_pos,
            &mut many.desired_neg,
        ] {
            v.resize(MAX_MODULES + 1, 0.5);
        }
        assert!(matches!(
            many.resume(&ctx(3)).unwrap_err().why,
            ResumeError::Modules { .. }
        ));
        assert!(serde_json::from_str::<Checkpoint>(&json.replace("seq", "sequence")).is_err());
    }

    #[test]
    fn forged_duties_and_values_are_refused() {
        let (_, cmd) = learned(4, 0.1);
        let mut v = saved(&cmd);
        v["duty_pos"][0] = 7.5.into();
        assert_eq!(
            refused(v),
            "checkpoint controller-3: duty_pos[0] is 7.5: outside [0, 1]"
        );
        let mut v = saved(&cmd);
        v["duty_neg"][3] = (-0.1).into();
        assert_eq!(
            refused(v),
            "checkpoint controller-3: duty_neg[3] is -0.1: outside [0, 1]"
        );
        // JSON has no NaN; a checkpoint built in memory can.
        let mut cp = Checkpoint::of_command(&cmd, &ctx(3).config);
        cp.duty_pos[1] = f64::NAN;
        assert_eq!(
            cp.resume(&ctx(3)).unwrap_err().to_string(),
            "checkpoint controller-3: duty_pos[1] is NaN: outside [0, 1]"
        );
        // serde_json writes NaN as null.
        let mut v = saved(&cmd);
        v["desired_pos"][2] = serde_json::Value::Null;
        assert_eq!(
            refused(v),
            "checkpoint controller-3: desired_pos[2] is NaN: not a learned amplitude (finite, > 0)"
        );
        let mut v = saved(&cmd);
        v["phi"] = serde_json::Value::Null;
        assert_eq!(
            refused(v),
            "checkpoint controller-3: phi[0] is NaN: not finite"
        );
        let mut v = saved(&cmd);
        v["duty_pos"] = 0.5.into();
        assert!(refused(v).starts_with("checkpoint controller-3: not a checkpoint of this format"));
        // The right count: 3 duties for a controller of 4 modules.
        let mut v = saved(&cmd);
        for k in ["duty_pos", "duty_neg", "desired_pos", "desired_neg"] {
            v[k].as_array_mut().unwrap().pop();
        }
        assert_eq!(
            refused(v),
            "checkpoint controller-3: it has 3 modules; this controller drives 4"
        );
        let mut v = saved(&cmd);
        v["phi"] = 0.9.into();
        assert_eq!(
            refused(v),
            "checkpoint controller-3: phi[0] is 0.9: outside the ILC's [-0.3, 0.3]"
        );
        let mut v = saved(&cmd);
        v["controller"] = (ControllerKind::Pid as u8).into();
        assert_eq!(
            refused(v),
            "checkpoint controller-3: it came from controller kind 2, not the ILC"
        );
    }

    #[test]
    fn another_version_role_or_config_is_refused() {
        let (_, cmd) = learned(4, 0.1);
        let mut v = saved(&cmd);
        v["version"] = 2.into();
        assert_eq!(
            refused(v),
            "checkpoint controller-3: version 2; this build reads version 1"
        );
        let mut v = saved(&cmd);
        v.as_object_mut().unwrap().remove("version");
        assert_eq!(
            refused(v),
            "checkpoint controller-3: version missing; this build reads version 1"
        );
        let mut v = saved(&cmd);
        v["role"] = "tracker".into();
        assert_eq!(
            refused(v),
            "checkpoint controller-3: role \"tracker\"; this process is \"controller\""
        );
        // The same file name with other gains.
        let mut other = ctx(3);
        other.config = ConfigId::of_file("ilc.toml", b"[ilc]\ngain = 0.9\n");
        let e = decode_checkpoint(saved(&cmd), &other)
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("checkpoint controller-3: config \"ilc.toml\" (fnv1a64:")
                && e.contains("this controller runs \"ilc.toml\" (fnv1a64:"),
            "{e}"
        );
        other.config = ConfigId::builtin();
        assert!(matches!(
            decode_checkpoint(saved(&cmd), &other).unwrap_err().why,
            ResumeError::Config { .. }
        ));
    }

    #[test]
    fn a_checkpoint_behind_the_topic_is_refused() {
        let (_, cmd) = learned(4, 0.1);
        let mut c = ctx(3);
        // The live predecessor's last command, not resumed from (its desired amplitude is not a
        // learned one), is ahead of the file.
        let mut seen = cmd;
        seen.iteration = cmd.iteration + 3;
        seen.header.seq = cmd.header.seq + 90;
        seen.desired_pos[0] = 0.0;
        c.seen = Some(seen);
        assert_eq!(
            decode_checkpoint(saved(&cmd), &c).unwrap_err().to_string(),
            "checkpoint controller-3: iteration 4 is behind iteration 7 of the last command on \
             the topic"
        );
        // A PID's commands have no iteration; their seq still counts.
        seen.controller = ControllerKind::Pid as u8;
        c.seen = Some(seen);
        assert_eq!(
            decode_checkpoint(saved(&cmd), &c).unwrap_err().to_string(),
            "checkpoint controller-3: seq 41 is behind seq 131 of the last command on the topic"
        );
        // The same command as the file (saved before the send), or one of another snake: taken.
        c.seen = Some(cmd);
        decode_checkpoint(saved(&cmd), &c).unwrap();
        seen.header.snake = 1;
        c.seen = Some(seen);
        decode_checkpoint(saved(&cmd), &c).unwrap();
    }

    proptest::proptest! {
        /// Any duties in [0, 1] are taken as they are; any one outside is refused by name.
        #[test]
        fn duties_in_range_are_taken_and_others_named(
            duties in proptest::collection::vec(0.0f64..=1.0, 8),
            bad in proptest::prop_oneof![-1e9f64..-1e-9, 1.000_001f64..1e9],
            at in 0usize..8,
        ) {
            let (_, mut cmd) = learned(2, 0.0);
            cmd.duty_pos[..4].copy_from_slice(&duties[..4]);
            cmd.duty_neg[..4].copy_from_slice(&duties[4..]);
            let r = decode_checkpoint(saved(&cmd), &ctx(3)).unwrap();
            for i in 0..4 {
                proptest::prop_assert!((f64::from(r.ilc.duty_pos[i]) - duties[i]).abs() < 1e-6);
                proptest::prop_assert!((f64::from(r.ilc.duty_neg[i]) - duties[4 + i]).abs() < 1e-6);
            }
            let (field, i) = if at < 4 { ("duty_pos", at) } else { ("duty_neg", at - 4) };
            let mut v = saved(&cmd);
            v[field][i] = bad.into();
            let e = decode_checkpoint(v, &ctx(3)).unwrap_err();
            let named = matches!(
                e.why,
                ResumeError::Value { field: f, module, value, .. }
                    if f == field && module == i && value == bad
            );
            proptest::prop_assert!(named, "{}", e);
        }
    }

    #[test]
    fn pid_duties_are_complementary() {
        let mut c = Controller::pid(&ControllerConfig::default()).unwrap();
        let mut s = SnakeState::new(0, 4).unwrap();
        s.gait_phase = 1.0;
        c.on_state(&s).unwrap();
        let cmd = c.command(0);
        for i in 0..4 {
            assert!((cmd.duty_pos[i] + cmd.duty_neg[i] - 1.0).abs() < 1e-6);
        }
        // Reference at phase 1.0 is positive for module 0, so it drives chamber A.
        assert!(cmd.duty_pos[0] > 0.5);
    }
}
