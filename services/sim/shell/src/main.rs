//! `srs-sim`: the simulator standing in for the radio link (the `link` role). It runs the snake
//! dynamics in real time or faster, honours gait commands exactly as the robot would (the
//! robot's dead man included), and publishes what the robot and the motion-capture system would:
//! telemetry at 60 Hz and marker frames at 120 Hz, plus the scenario's world.
//!
//! With `--natnet IP` its motion capture goes out as an OptiTrack NatNet server instead of as
//! MocapFrame (`natnet.rs`), for the mocap role to bring in as from Motive.
//!
//! With `--fil-link PATH` it is the robot instead (firmware in the loop, `fil_link.rs`): the
//! master and module firmware run on the physics and the master's UART is a pseudo-terminal at
//! PATH, for `srs-radio --port PATH`; only motion capture and the world are published here.

mod fil_link;
mod natnet;

use anyhow::{Context, Result, bail};
use clap::Parser;
use srs_msgs::{GaitCommand, MocapFrame, Telemetry, World, WorldSpec};
use srs_runtime::{Checkpoint, CommonArgs, Flow, Pub, Shell, Sub, init_tracing, now_ns};
use srs_scenario::Scenario;
use srs_sim::checkpoint::{self as sim_checkpoint, ScenarioId, SimCheckpoint, SimRun};
use srs_sim::robot::{apply_command, mocap, telemetry};
use srs_sim::{Pose, Sim, SimParams};
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(
    version,
    about = "SRS simulator: the snake's dynamics in place of the radio link"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Simulator parameters (TOML; default: the built-in set, services/sim/params/default.toml).
    #[arg(long)]
    params: Option<PathBuf>,
    /// Scenario file: start pose, seed, variation and obstacles.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Sim seconds per wall second; 0 runs as fast as the CPU allows.
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Snakes served by this process, e.g. `0..4` (default: the one of --snake).
    #[arg(long)]
    snakes: Option<String>,
    /// Seed of the fabrication variations and sensor noise (default: the scenario's, else 1).
    #[arg(long)]
    seed: Option<u64>,
    /// Integration step, s (at most 1 ms).
    #[arg(long, default_value_t = 0.001)]
    dt: f64,
    #[command(flatten)]
    fil: fil_link::FilArgs,
    #[command(flatten)]
    natnet: natnet::NatNetArgs,
}

fn parse_snakes(spec: &str) -> Result<Vec<u16>> {
    let bad = || format!("--snakes {spec:?}: expected N, A..B (B excluded) or A..=B");
    if let Some((a, b)) = spec.split_once("..") {
        let a: u16 = a.trim().parse().with_context(bad)?;
        let (b, inclusive) = match b.strip_prefix('=') {
            Some(b) => (b, true),
            None => (b, false),
        };
        let b: u16 = b.trim().parse().with_context(bad)?;
        let v: Vec<u16> = if inclusive {
            (a..=b).collect()
        } else {
            (a..b).collect()
        };
        if v.is_empty() {
            bail!("{}: the range is empty", bad());
        }
        Ok(v)
    } else {
        Ok(vec![spec.trim().parse().with_context(bad)?])
    }
}

/// Publishes the world once; the port is kept so late subscribers get it from the history.
fn publish_world(shell: &Shell, snake: u16, w: WorldSpec) -> Result<Pub<World>> {
    let mut wp = shell.publisher_for::<World>(snake)?;
    wp.send(World {
        world: w,
        ..Default::default()
    })?;
    Ok(wp)
}

/// This run's checkpoint of a snake, if there is one: unreadable or refused is an error.
fn load_checkpoint(c: &Checkpoint, run: &SimRun) -> Result<Option<SimCheckpoint>> {
    let Some(v) = c.load::<serde_json::Value>()? else {
        return Ok(None);
    };
    Ok(Some(sim_checkpoint::decode(v, run)?))
}

struct Snake {
    id: u16,
    sim: Sim,
    checkpoint: Checkpoint,
    next_checkpoint: Instant,
    /// Sim time the run had covered when this process took over (from the checkpoint), s.
    time_base: f64,
    /// Whose checkpoints this snake writes.
    run: SimRun,
    telemetry: Pub<Telemetry>,
    /// None when motion capture goes out over NatNet.
    mocap: Option<Pub<MocapFrame>>,
    commands: Sub<GaitCommand>,
    next_telemetry: f64,
    next_mocap: f64,
    cmd_seq: u64,
    mocap_frame: u64,
}

fn main() -> Result<()> {
    let args = Args::parse();
    init_tracing(args.common.log_format);
    if !(args.speed.is_finite() && args.speed >= 0.0) {
        bail!(
            "--speed {}: must be >= 0 (0 = as fast as possible)",
            args.speed
        );
    }
    let scenario = args
        .scenario
        .as_ref()
        .map(|p| Scenario::load(p).with_context(|| format!("loading scenario {}", p.display())))
        .transpose()?;
    // The run's identity in the checkpoints: a checkpoint of another scenario is not resumed.
    let scenario_id = match (&args.scenario, &scenario) {
        (Some(p), Some(s)) => ScenarioId::of_file(
            &s.name,
            &std::fs::read(p).with_context(|| format!("reading scenario {}", p.display()))?,
        ),
        _ => ScenarioId::builtin(),
    };
    let mut params = match &args.params {
        Some(p) => {
            SimParams::load(p).with_context(|| format!("loading sim params {}", p.display()))?
        }
        None => SimParams::default(),
    };
    if let Some(v) = scenario.as_ref().and_then(|s| s.variation.as_ref()) {
        params = params.with_variation(v.chamber_gain, v.flow_rate);
    }
    params.validate()?;
    let seed = args
        .seed
        .or(scenario.as_ref().and_then(|s| s.seed))
        .unwrap_or(1);
    let snakes = match &args.snakes {
        Some(s) => parse_snakes(s)?,
        None => vec![args.common.snake],
    };
    let world = scenario
        .as_ref()
        .map(Scenario::world)
        .transpose()?
        .flatten();
    let start_pose = scenario
        .as_ref()
        .and_then(|s| s.start.as_ref())
        .map(|p| Pose {
            x: p.x,
            y: p.y,
            theta: p.theta,
        });
    if let Some(link) = &args.fil.fil_link {
        if args.natnet.natnet.is_some() {
            bail!(
                "--natnet with --fil-link: the firmware-in-the-loop robot publishes its mocap itself"
            );
        }
        if snakes.len() != 1 {
            bail!(
                "--fil-link hosts the firmware of one robot; --snakes names {}",
                snakes.len()
            );
        }
        if args.speed != 1.0 {
            bail!(
                "--speed {}: firmware in the loop runs in real time (the radio service at the \
                 other end of the line keeps wall-clock time)",
                args.speed
            );
        }
        let mut sim = Sim::new(params, seed)?;
        if let Some(p) = start_pose {
            sim.set_pose(p)?;
        }
        return fil_link::run(&args.common, &args.fil, link, sim, world, args.dt);
    }
    let tel_period = 1.0 / params.sensors.telemetry_rate_hz;
    let mocap_period = 1.0 / params.sensors.mocap_rate_hz;

    let mut shell = Shell::new("link", "sim", &args.common)?;
    shell.set_tick(Duration::from_millis(1));
    let mut worlds = Vec::new();
    let mut fleet = Vec::new();
    let mut resume_ns = 0u64;
    for (k, &id) in snakes.iter().enumerate() {
        let mut sim = Sim::new(params.clone(), seed.wrapping_add(k as u64))?;
        if let Some(p) = start_pose {
            sim.set_pose(p)?;
        }
        // Warm restart: a checkpoint of this run means the snake was already out there; put it
        // back where it was (at rest) and carry the sim clock on from there, so nothing
        // downstream sees time run backwards. One that is not of this run, or holds a state
        // the snake cannot be in, is refused: the snake starts cold at the scenario's start.
        let run = SimRun {
            snake: id,
            scenario: scenario_id.clone(),
            arena: scenario.as_ref().and_then(|s| s.arena),
            start: sim.pose(),
            now_ns: now_ns(),
        };
        let checkpoint = Checkpoint::new(&args.common.prefix, sim_checkpoint::ROLE, id);
        let mut time_base = 0.0;
        match load_checkpoint(&checkpoint, &run) {
            Ok(Some(c)) => {
                sim.set_pose(c.pose())?;
                resume_ns = resume_ns.max(c.stamp_ns.saturating_add(1_000_000));
                time_base = c.time_s;
                tracing::info!(
                    snake = id,
                    x = c.x,
                    y = c.y,
                    theta = c.theta,
                    time_s = c.time_s,
                    "resumed from the checkpoint of the previous process"
                );
            }
            Ok(None) => {}
            Err(e) => tracing::warn!(
                snake = id,
                file = %checkpoint.path().display(),
                reason = %format!("{e:#}"),
                "refused the checkpoint; starting cold at the scenario's start"
            ),
        }
        if let Some(w) = world {
            worlds.push(publish_world(&shell, id, w)?);
        }
        fleet.push(Snake {
            id,
            sim,
            checkpoint,
            next_checkpoint: Instant::now(),
            time_base,
            run,
            telemetry: shell.publisher_for(id)?,
            mocap: if args.natnet.natnet.is_some() {
                None
            } else {
                Some(shell.publisher_for(id)?)
            },
            commands: shell.subscriber_for(id)?,
            next_telemetry: 0.0,
            next_mocap: 0.0,
            cmd_seq: 0,
            mocap_frame: 0,
        });
    }
    tracing::info!(snakes = ?snakes, speed = args.speed, seed, "simulating");
    let dt = args.dt;
    let speed = args.speed;
    let realtime = speed == 1.0;
    let mut natnet = match args.natnet.natnet {
        Some(ip) => {
            let scene = fleet
                .iter()
                .map(|s| srs_mocap::SceneSnake {
                    id: s.id,
                    modules: s.sim.modules(),
                    module_length_m: s.sim.params().body.module_arc_m,
                })
                .collect();
            Some(natnet::NatNetLink::open(&args.natnet, ip, scene, realtime)?)
        }
        None => None,
    };
    let epoch_ns = now_ns().max(resume_ns);
    let start = Instant::now();
    shell.run(|ctx| {
        let wall = start.elapsed().as_secs_f64();
        // As fast as possible: a slice of sim time per pass, so commands still get read.
        let target = if speed == 0.0 {
            fleet.first().map_or(0.0, |s| s.sim.time()) + 0.02
        } else {
            wall * speed
        };
        if let Some(n) = natnet.as_mut() {
            n.serve(ctx);
        }
        for (k, s) in fleet.iter_mut().enumerate() {
            while let Some(c) = s.commands.recv()? {
                match apply_command(&mut s.sim, &c) {
                    Ok(()) => s.cmd_seq = c.header.seq,
                    Err(e) => ctx.report_error(&anyhow::anyhow!(
                        "snake {}: command seq {} refused: {e}",
                        s.id,
                        c.header.seq
                    )),
                }
            }
            while s.sim.time() + dt * 0.5 < target {
                s.sim.step(dt)?;
                let t = s.sim.time();
                let stamp = if realtime {
                    now_ns()
                } else {
                    epoch_ns + (t * 1e9) as u64
                };
                if t + 1e-9 >= s.next_mocap {
                    s.next_mocap += mocap_period;
                    s.mocap_frame += 1;
                    let mut m = mocap(&mut s.sim, s.id, s.mocap_frame)?;
                    m.capture_ns = stamp;
                    match (&mut s.mocap, natnet.as_mut()) {
                        (Some(p), _) => {
                            p.send_at(m, stamp)?;
                        }
                        (None, Some(n)) => n.stage(k, s.mocap_frame, m.markers(), t, stamp, ctx),
                        (None, None) => {}
                    }
                }
                if t + 1e-9 >= s.next_telemetry {
                    s.next_telemetry += tel_period;
                    let tel = telemetry(&mut s.sim, s.id, s.cmd_seq)?;
                    s.telemetry.send_at(tel, stamp)?;
                }
            }
            // Outside the step loop and on the wall clock: a run as fast as the CPU allows must
            // not write a file per 50 ms of sim time. 20 Hz puts a restarted snake back within
            // a few cm.
            if ctx.now >= s.next_checkpoint {
                s.next_checkpoint = ctx.now + Duration::from_millis(50);
                let stamp_ns = if realtime {
                    now_ns()
                } else {
                    epoch_ns + (s.sim.time() * 1e9) as u64
                };
                let c = s
                    .run
                    .checkpoint(s.sim.pose(), s.time_base + s.sim.time(), stamp_ns);
                if let Err(e) = s.checkpoint.save(&c) {
                    ctx.report_error(&e);
                }
            }
        }
        if speed > 0.0 {
            // Wake for the next step due.
            ctx.wake_at(start + Duration::from_secs_f64((target + dt) / speed));
        } else {
            ctx.wake_at(ctx.now);
        }
        Ok(Flow::Continue)
    })
}
