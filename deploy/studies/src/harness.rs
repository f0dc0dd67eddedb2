//! Sim, sensing and controller wired together in one process on the sim clock, with the same
//! rates and messages as the pipeline: telemetry at the robot's rate, mocap at the camera rate,
//! commands at the controller's rate (the PID on every sample).

use anyhow::Result;
use srs_controller::{Controller, ControllerConfig};
use srs_msgs::{GaitCommand, SnakeState, Steering};
use srs_sensing::{Sensing, SensingConfig};
use srs_sim::robot::{apply_command, mocap, telemetry};
use srs_sim::{Pose, Sim, SimParams};

/// Which controller closes the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Law {
    /// The scenario's gait with fixed duties.
    OpenLoop,
    Ilc,
    Pid,
}

impl Law {
    pub fn as_str(self) -> &'static str {
        match self {
            Law::OpenLoop => "open loop",
            Law::Ilc => "ILC",
            Law::Pid => "PID",
        }
    }
}

/// What one millisecond of the loop produced.
#[derive(Debug, Clone, Copy)]
pub struct Tick {
    pub t: f64,
    /// The snake state computed from the telemetry sent this step, if any.
    pub state: Option<SnakeState>,
    /// The command sent this step, if any.
    pub command: Option<GaitCommand>,
}

pub struct Harness {
    pub sim: Sim,
    sensing: Sensing,
    controller: Option<Controller>,
    open_loop: GaitCommand,
    dt: f64,
    tel_period: f64,
    mocap_period: f64,
    cmd_period: f64,
    next_tel: f64,
    next_mocap: f64,
    next_cmd: f64,
    tel_seq: u64,
    mocap_seq: u64,
    cmd_seq: u64,
    last_command: GaitCommand,
}

fn stamp(t: f64) -> u64 {
    (t * 1e9).round() as u64
}

impl Harness {
    pub fn new(
        params: SimParams,
        seed: u64,
        cfg: &ControllerConfig,
        law: Law,
        start: Pose,
    ) -> Result<Self> {
        let tel_period = 1.0 / params.sensors.telemetry_rate_hz;
        let mocap_period = 1.0 / params.sensors.mocap_rate_hz;
        let mut sim = Sim::new(params, seed)?;
        sim.set_pose(start)?;
        let controller = match law {
            Law::OpenLoop => None,
            Law::Ilc => Some(Controller::ilc(cfg)?),
            Law::Pid => Some(Controller::pid(cfg)?),
        };
        let n = cfg.gait.modules;
        let mut open_loop = GaitCommand::new(0, n)?;
        open_loop.frequency = cfg.gait.frequency;
        open_loop.phase_delay = cfg.gait.phase_delay;
        open_loop.phi = cfg.gait.phi;
        open_loop.enable = u8::from(cfg.gait.enable);
        open_loop.duty_pos[..n].fill(f64::from(cfg.ilc.initial_duty));
        open_loop.duty_neg[..n].fill(f64::from(cfg.ilc.initial_duty));
        Ok(Self {
            sim,
            sensing: Sensing::new(SensingConfig::default()),
            controller,
            open_loop,
            dt: 0.001,
            tel_period,
            mocap_period,
            cmd_period: 1.0 / cfg.gait.command_rate,
            next_tel: 0.0,
            next_mocap: 0.0,
            next_cmd: 0.0,
            tel_seq: 0,
            mocap_seq: 0,
            cmd_seq: 0,
            last_command: open_loop,
        })
    }

    pub fn time(&self) -> f64 {
        self.sim.time()
    }

    pub fn last_command(&self) -> &GaitCommand {
        &self.last_command
    }

    pub fn controller(&self) -> Option<&Controller> {
        self.controller.as_ref()
    }

    /// Sets the open-loop steering offset (no effect on a closed-loop law: use `steer`).
    pub fn set_open_loop_phi(&mut self, phi: f64) {
        self.open_loop.phi = phi;
    }

    /// Feeds a steering message to the controller (the tracker's output).
    pub fn steer(&mut self, s: &Steering) {
        match &mut self.controller {
            Some(c) => c.on_steering(s),
            None => self.open_loop.phi = s.phi,
        }
    }

    fn send(&mut self, mut c: GaitCommand) -> Result<GaitCommand> {
        self.cmd_seq += 1;
        c.header.seq = self.cmd_seq;
        c.header.stamp_ns = stamp(self.sim.time());
        apply_command(&mut self.sim, &c)?;
        self.last_command = c;
        Ok(c)
    }

    /// Advances the loop by one integration step.
    pub fn step(&mut self) -> Result<Tick> {
        let t = self.sim.time();
        let mut tick = Tick {
            t,
            state: None,
            command: None,
        };
        if t + 1e-9 >= self.next_mocap {
            self.next_mocap += self.mocap_period;
            self.mocap_seq += 1;
            let mut m = mocap(&mut self.sim, 0, self.mocap_seq)?;
            m.header.seq = self.mocap_seq;
            m.header.stamp_ns = stamp(t);
            self.sensing.on_mocap(&m)?;
        }
        if t + 1e-9 >= self.next_tel {
            self.next_tel += self.tel_period;
            self.tel_seq += 1;
            let mut tel = telemetry(&mut self.sim, 0, self.cmd_seq)?;
            tel.header.seq = self.tel_seq;
            tel.header.stamp_ns = stamp(t);
            let s = self.sensing.on_telemetry(&tel)?;
            if let Some(c) = &mut self.controller {
                c.on_state(&s)?;
            }
            tick.state = Some(s);
        }
        let per_sample = tick.state.is_some()
            && self
                .controller
                .as_ref()
                .is_some_and(|c| c.acts_per_sample());
        if t + 1e-9 >= self.next_cmd || per_sample {
            if t + 1e-9 >= self.next_cmd {
                self.next_cmd += self.cmd_period;
            }
            let c = match &self.controller {
                Some(c) => c.command(0),
                None => self.open_loop,
            };
            tick.command = Some(self.send(c)?);
        }
        self.sim.step(self.dt)?;
        Ok(tick)
    }

    /// Runs until sim time `until`, calling `f` on every tick.
    pub fn run_until(&mut self, until: f64, mut f: impl FnMut(&Self, &Tick)) -> Result<()> {
        while self.sim.time() < until - 1e-9 {
            let tick = self.step()?;
            f(self, &tick);
        }
        Ok(())
    }
}
