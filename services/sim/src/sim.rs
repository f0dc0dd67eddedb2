//! The stepped simulator of one snake.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use srs_control::{ChamberValves, Gait, GaitOutput, GaitParams, Half, MAX_MODULES};

use crate::SimError;
use crate::params::{MAX_POINTS_PER_MODULE, MAX_STEP_S, MIN_STEP_S, SimParams};
use crate::sensors::HallCalibration;

/// Mass points: sub-arcs of every module plus one per rigid piece.
const MAX_POINTS: usize = MAX_MODULES * MAX_POINTS_PER_MODULE + MAX_MODULES + 1;
/// Motion-capture markers: both ends of every module.
pub const MAX_MARKERS: usize = 2 * MAX_MODULES;
/// Longest valve delay the shift register holds, in steps.
const MAX_DELAY_STEPS: u32 = 63;

/// Centroid pose in the world: position [m], heading θ [rad] in (−π, π],
/// counter-clockwise, along the mean body axis towards the head (srs-geom's pose).
pub use srs_geom::Pose2 as Pose;
use srs_geom::{Matrix3, Point2, Vector2, Vector3, solve3, wrap_angle};

/// Fabrication factors drawn for one chamber.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChamberVariation {
    /// Multiplies the chamber's bending gain [-].
    pub gain: f64,
    /// Multiplies the chamber's fill and vent rate [-].
    pub flow: f64,
    /// Valve delay [s].
    pub delay_s: f64,
}

/// Raw curvature-sensor readings, as the robot would report them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorSample {
    /// Sim time of the sample [s].
    pub t: f64,
    pub modules: usize,
    /// Hall ADC codes, head to tail; invert with [`HallCalibration::angle_from_counts`].
    pub raw: [u16; MAX_MODULES],
}

/// One motion-capture frame: marker positions in the world [m].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MocapFrame {
    /// Sim time of the frame [s].
    pub t: f64,
    /// Valid entries in `points`.
    pub count: usize,
    /// For module i (head to tail): `points[2i]` its head end, `points[2i+1]` its tail end.
    pub points: [Point2; MAX_MARKERS],
}

/// A piece of the body in walk order, tail to head.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Piece {
    /// Rigid cap or connector of this length [m].
    Rigid(f64),
    /// Bending module by index (head = 0).
    Module(usize),
}

/// Tail cap, module n-1, connector, …, module 0, head cap.
#[derive(Debug, Clone, Copy)]
struct Layout {
    pieces: [Piece; 2 * MAX_MODULES + 1],
    count: usize,
}

impl Layout {
    fn new(n: usize, cap: f64, connector: f64) -> Self {
        let mut pieces = [Piece::Rigid(0.0); 2 * MAX_MODULES + 1];
        let mut count = 0;
        let mut push = |p| {
            pieces[count] = p;
            count += 1;
        };
        push(Piece::Rigid(cap));
        for idx in (0..n).rev() {
            if idx != n - 1 {
                push(Piece::Rigid(connector));
            }
            push(Piece::Module(idx));
        }
        push(Piece::Rigid(cap));
        Self { pieces, count }
    }

    fn pieces(&self) -> &[Piece] {
        &self.pieces[..self.count]
    }
}

#[derive(Debug, Clone, Copy)]
struct Chamber {
    var: ChamberVariation,
    /// Pressure as a fraction of the supply pressure [-].
    p: f64,
    /// Past valve states, bit k = k steps ago (pure delay).
    history: u64,
    delay_steps: u32,
    vent_keep: f64,
}

impl Chamber {
    fn new(var: ChamberVariation) -> Self {
        Self {
            var,
            p: 0.0,
            history: 0,
            delay_steps: 0,
            vent_keep: 1.0,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Module {
    a: Chamber,
    b: Chamber,
    /// First pole of Eq. 4 (intermediate state) [rad].
    stage1: f64,
    /// Bend angle of the module = κ·arc [rad].
    bend: f64,
}

/// One simulated snake. Cheap: fixed-size arrays, no heap.
#[derive(Debug, Clone)]
pub struct Sim {
    params: SimParams,
    n: usize,
    layout: Layout,
    npts: usize,
    // Per point constants.
    mass: [f64; MAX_POINTS],
    normal: [f64; MAX_POINTS],
    total_mass: f64,
    own_inertia: f64,
    // Shape in the body frame (current and previous step).
    rx: [f64; MAX_POINTS],
    ry: [f64; MAX_POINTS],
    /// Shape velocity in the body frame, friction tensor A = μ_n I + (μ_t − μ_n) t tᵀ.
    scratch: Scratch,
    /// Σ m |r|² + own inertia of the pieces, and the shape's angular momentum Σ m r × ṙ.
    inertia: f64,
    shape_h: f64,
    tx: [f64; MAX_POINTS],
    ty: [f64; MAX_POINTS],
    markers_b: [Point2; MAX_MARKERS],
    modules: [Module; MAX_MODULES],
    // Rigid motion of the body frame.
    pos: Point2,
    theta: f64,
    vel: Vector2,
    omega: f64,
    ang_mom: f64,
    t: f64,
    // Command side.
    gait: Option<Gait>,
    /// Valve PWM duties (A, B) set from outside (firmware in the loop); while set they replace
    /// the internal gait and its dead man, which the firmware then owns.
    external: Option<[(f32, f32); MAX_MODULES]>,
    last_cmd: f64,
    cycles: f64,
    running: bool,
    supply_start: Option<f64>,
    out: GaitOutput,
    // Step-dependent constants.
    cached_dt: f64,
    /// 1 − supply flow fraction; decays by `supply_keep` per step once started.
    supply_deficit: f64,
    supply_keep: f64,
    /// World velocity one step earlier (Newton predictor).
    vel_prev: Vector2,
    omega_prev: f64,
    keep1: f64,
    keep2: f64,
    noise: ChaCha8Rng,
    newton_iterations: u64,
    steps: u64,
}

/// Per-point values of one step: shape velocity, friction tensor, and the
/// shape walked in the tail frame before it is centred and rotated.
#[derive(Debug, Clone)]
struct Scratch {
    sx: [f64; MAX_POINTS],
    sy: [f64; MAX_POINTS],
    axx: [f64; MAX_POINTS],
    axy: [f64; MAX_POINTS],
    ayy: [f64; MAX_POINTS],
    wx: [f64; MAX_POINTS],
    wy: [f64; MAX_POINTS],
    wtx: [f64; MAX_POINTS],
    wty: [f64; MAX_POINTS],
}

impl Sim {
    /// Builds a snake at rest, straight, centroid at the origin heading +x.
    /// `seed` draws the fabrication variations and the sensor noise.
    pub fn new(params: SimParams, seed: u64) -> Result<Self, SimError> {
        params.validate()?;
        let n = params.body.modules;
        let mut var_rng = ChaCha8Rng::seed_from_u64(seed);
        let mut noise = ChaCha8Rng::seed_from_u64(seed);
        noise.set_stream(1);
        let v = &params.variation;
        let mut draw = || ChamberVariation {
            gain: 1.0 + v.chamber_gain * var_rng.random_range(-1.0..=1.0),
            flow: 1.0 + v.flow_rate * var_rng.random_range(-1.0..=1.0),
            delay_s: v.valve_delay_s * var_rng.random_range(0.0..=1.0),
        };
        let mut modules = [Module {
            a: Chamber::new(ChamberVariation {
                gain: 1.0,
                flow: 1.0,
                delay_s: 0.0,
            }),
            b: Chamber::new(ChamberVariation {
                gain: 1.0,
                flow: 1.0,
                delay_s: 0.0,
            }),
            stage1: 0.0,
            bend: 0.0,
        }; MAX_MODULES];
        for m in modules.iter_mut().take(n) {
            m.a = Chamber::new(draw());
            m.b = Chamber::new(draw());
        }

        let b = &params.body;
        let k = b.points_per_module;
        let g = params.friction.gravity_m_s2;
        let layout = Layout::new(n, b.end_cap_m, b.connector_m);
        let mut mass = [0.0; MAX_POINTS];
        let mut j = 0;
        let mut own_inertia = 0.0;
        let sub = b.module_arc_m / k as f64;
        let msub = b.module_mass_kg / k as f64;
        for piece in layout.pieces() {
            match *piece {
                Piece::Rigid(len) => {
                    mass[j] = b.rigid_mass_kg;
                    own_inertia += b.rigid_mass_kg * len * len / 12.0;
                    j += 1;
                }
                Piece::Module(_) => {
                    for _ in 0..k {
                        mass[j] = msub;
                        own_inertia += msub * sub * sub / 12.0;
                        j += 1;
                    }
                }
            }
        }
        let npts = j;
        let mut normal = [0.0; MAX_POINTS];
        for i in 0..npts {
            normal[i] = mass[i] * g;
        }
        let total_mass = mass[..npts].iter().sum();
        let sim_initial_flow = params.actuator.supply_initial_flow;

        let mut sim = Self {
            params,
            n,
            layout,
            npts,
            mass,
            normal,
            total_mass,
            own_inertia,
            rx: [0.0; MAX_POINTS],
            ry: [0.0; MAX_POINTS],
            scratch: Scratch {
                sx: [0.0; MAX_POINTS],
                sy: [0.0; MAX_POINTS],
                axx: [0.0; MAX_POINTS],
                axy: [0.0; MAX_POINTS],
                ayy: [0.0; MAX_POINTS],
                wx: [0.0; MAX_POINTS],
                wy: [0.0; MAX_POINTS],
                wtx: [0.0; MAX_POINTS],
                wty: [0.0; MAX_POINTS],
            },
            inertia: 0.0,
            shape_h: 0.0,
            tx: [0.0; MAX_POINTS],
            ty: [0.0; MAX_POINTS],
            markers_b: [Point2::origin(); MAX_MARKERS],
            modules,
            pos: Point2::origin(),
            theta: 0.0,
            vel: Vector2::zeros(),
            omega: 0.0,
            ang_mom: 0.0,
            t: 0.0,
            gait: None,
            external: None,
            last_cmd: f64::NEG_INFINITY,
            cycles: 0.0,
            running: false,
            supply_start: None,
            out: GaitOutput {
                modules: n,
                ..GaitOutput::default()
            },
            cached_dt: f64::NAN,
            supply_deficit: 1.0 - sim_initial_flow,
            supply_keep: 1.0,
            vel_prev: Vector2::zeros(),
            omega_prev: 0.0,
            keep1: 1.0,
            keep2: 1.0,
            noise,
            newton_iterations: 0,
            steps: 0,
        };
        sim.update_shape(0.0);
        Ok(sim)
    }

    /// Places the centroid (at rest) at a world pose.
    pub fn set_pose(&mut self, pose: Pose) -> Result<(), SimError> {
        for (name, value) in [
            ("pose.x", pose.x),
            ("pose.y", pose.y),
            ("pose.theta", pose.theta),
        ] {
            if !value.is_finite() {
                return Err(SimError::Param {
                    name,
                    value,
                    why: "must be finite",
                });
            }
        }
        self.pos = pose.position();
        self.theta = pose.theta;
        self.vel = Vector2::zeros();
        self.omega = 0.0;
        self.vel_prev = Vector2::zeros();
        self.omega_prev = 0.0;
        self.ang_mom = 0.0;
        Ok(())
    }

    /// Accepts a gait command (the same [`GaitParams`] the robot honours)
    /// received at sim time `now` [s]; a valid command re-arms the dead man.
    /// An invalid one is refused and does not.
    pub fn set_command(&mut self, cmd: GaitParams, now: f64) -> Result<(), SimError> {
        if !now.is_finite() {
            return Err(SimError::CommandTime(now));
        }
        let gait = Gait::new(cmd)?;
        if cmd.modules != self.n {
            return Err(SimError::ModuleMismatch {
                got: cmd.modules,
                have: self.n,
            });
        }
        self.gait = Some(gait);
        self.external = None;
        self.last_cmd = now;
        Ok(())
    }

    /// Drives the valves from outside: `duties[i]` = (A, B) PWM duty of module `i`, as the
    /// module controller's timers put out (A open at the start of each 1/60 s PWM period, B at
    /// its end, docs/algorithms.md#eq-1-gait). From now on the internal gait and its dead man are
    /// bypassed — the caller is the robot's firmware and owns both — until the next
    /// [`Sim::set_command`].
    pub fn set_valve_duties(&mut self, duties: &[(f32, f32)]) -> Result<(), SimError> {
        if duties.len() != self.n {
            return Err(SimError::ModuleMismatch {
                got: duties.len(),
                have: self.n,
            });
        }
        let mut d = [(0.0, 0.0); MAX_MODULES];
        for (module, (o, &(a, b))) in d.iter_mut().zip(duties).enumerate() {
            for value in [a, b] {
                if !(value.is_finite() && (0.0..=1.0).contains(&value)) {
                    return Err(SimError::Duty { module, value });
                }
            }
            *o = (a, b);
        }
        self.external = Some(d);
        Ok(())
    }

    /// Advances by `dt` seconds, `1 µs ≤ dt ≤ 1 ms`.
    pub fn step(&mut self, dt: f64) -> Result<(), SimError> {
        if !step_ok(dt) {
            return Err(SimError::Step(dt));
        }
        if dt != self.cached_dt {
            self.cache_step(dt);
        }
        self.step_gait(dt);
        self.step_actuators(dt);
        self.update_shape(1.0 / dt);
        self.solve_body(dt);
        self.t += dt;
        self.steps += 1;
        Ok(())
    }

    /// Steps until `duration` has elapsed, in equal steps of at most `dt`
    /// (an error if that makes a step shorter than 1 µs).
    pub fn advance(&mut self, duration: f64, dt: f64) -> Result<(), SimError> {
        if !(duration.is_finite() && duration >= 0.0) {
            return Err(SimError::Step(duration));
        }
        if !step_ok(dt) {
            return Err(SimError::Step(dt));
        }
        let steps = (duration / dt).ceil();
        if steps > 0.0 {
            let h = duration / steps;
            for _ in 0..steps as u64 {
                self.step(h)?;
            }
        }
        Ok(())
    }

    fn cache_step(&mut self, dt: f64) {
        let a = &self.params.actuator;
        self.keep1 = (-dt / a.tau1_s).exp();
        self.keep2 = (-dt / a.tau2_s).exp();
        self.supply_keep = if a.supply_rise_s > 0.0 {
            (-dt / a.supply_rise_s).exp()
        } else {
            0.0
        };
        let vent = a.vent_rate_hz;
        for m in self.modules.iter_mut().take(self.n) {
            for c in [&mut m.a, &mut m.b] {
                c.vent_keep = (-vent * c.var.flow * dt).exp();
                c.delay_steps = ((c.var.delay_s / dt).round() as u32).min(MAX_DELAY_STEPS);
            }
        }
        self.cached_dt = dt;
    }

    fn step_gait(&mut self, dt: f64) {
        if let Some(duties) = self.external {
            self.step_external(&duties);
            return;
        }
        let alive = self.t - self.last_cmd <= self.params.safety.deadman_s;
        match self.gait {
            Some(g) if alive && g.params().enabled => {
                if !self.running {
                    // Gait clock restarts whenever the gait (re)starts, so periods count from 0.
                    self.cycles = 0.0;
                    self.running = true;
                    self.supply_start.get_or_insert(self.t);
                }
                self.out = g.valve_states_at(self.cycles, self.t);
                self.cycles += f64::from(g.params().frequency_hz) * dt;
            }
            _ => {
                // Dead man, disabled or never commanded: every chamber vents.
                self.running = false;
                self.out = GaitOutput {
                    modules: self.n,
                    ..GaitOutput::default()
                };
            }
        }
    }

    /// Valve states from externally set duties, with the gait's PWM convention.
    fn step_external(&mut self, duties: &[(f32, f32); MAX_MODULES]) {
        let period = f64::from(srs_control::MAX_PWM_PERIOD_S);
        let x = self.t / period;
        let frac = (x - x.floor()).clamp(0.0, 1.0 - f64::EPSILON);
        let mut out = GaitOutput {
            modules: self.n,
            ..GaitOutput::default()
        };
        for (d, &(a, b)) in out.drive.iter_mut().zip(duties).take(self.n) {
            d.half = if b > a {
                Half::Negative
            } else {
                Half::Positive
            };
            d.duty_a = a;
            d.duty_b = b;
            d.valves = ChamberValves {
                a: frac < f64::from(a),
                b: frac >= 1.0 - f64::from(b),
            };
        }
        if out.drives().iter().any(|d| d.valves.a || d.valves.b) {
            self.supply_start.get_or_insert(self.t);
        }
        self.running = false;
        self.out = out;
    }

    fn step_actuators(&mut self, dt: f64) {
        let a = &self.params.actuator;
        // Supply flow fraction: 1 − (1 − initial)·exp(−(t − t_start)/rise), stepped.
        if self.supply_start.is_some() {
            self.supply_deficit *= self.supply_keep;
        }
        let fill = a.fill_rate_hz * (1.0 - self.supply_deficit) * dt;
        let gain = a.full_bend_rad * a.supply_pressure_kpa / a.reference_pressure_kpa;
        let (k1, k2) = (self.keep1, self.keep2);
        for (m, d) in self
            .modules
            .iter_mut()
            .zip(self.out.drive.iter())
            .take(self.n)
        {
            for (c, open) in [(&mut m.a, d.valves.a), (&mut m.b, d.valves.b)] {
                c.history = (c.history << 1) | u64::from(open);
                if (c.history >> c.delay_steps) & 1 == 1 {
                    // Exact first-order fill towards the supply pressure.
                    c.p += (1.0 - c.p) * one_minus_exp_neg(fill * c.var.flow);
                } else {
                    c.p *= c.vent_keep;
                }
            }
            // Eq. 4: second-order response with real poles τ1, τ2 (exact per-pole update).
            let target = gain * (m.a.var.gain * m.a.p - m.b.var.gain * m.b.p);
            m.stage1 = target + (m.stage1 - target) * k1;
            m.bend = m.stage1 + (m.bend - m.stage1) * k2;
        }
    }

    /// Body-frame positions and tangents of every mass point from the bends,
    /// with the shape velocity (backward difference, `inv_dt` = 1/dt, 0 for none)
    /// and the per-point quantities the body solve needs.
    fn update_shape(&mut self, inv_dt: f64) {
        let b = &self.params.body;
        let k = b.points_per_module;
        let sub = b.module_arc_m / k as f64;
        let n = self.n;
        let (mut px, mut py) = (0.0f64, 0.0f64);
        let (mut dx, mut dy) = (1.0f64, 0.0f64);
        let mut psi = 0.0;
        let mut psi_m = 0.0;
        let mut j = 0;
        let mass = &self.mass;
        let Scratch {
            sx,
            sy,
            axx,
            axy,
            ayy,
            wx: rx,
            wy: ry,
            wtx: tx,
            wty: ty,
        } = &mut self.scratch;
        for piece in self.layout.pieces() {
            match *piece {
                Piece::Rigid(len) => {
                    rx[j] = px + 0.5 * len * dx;
                    ry[j] = py + 0.5 * len * dy;
                    tx[j] = dx;
                    ty[j] = dy;
                    psi_m += mass[j] * psi;
                    px += len * dx;
                    py += len * dy;
                    j += 1;
                }
                Piece::Module(idx) => {
                    self.markers_b[2 * idx + 1] = Point2::new(px, py);
                    let half = 0.5 * self.modules[idx].bend / k as f64;
                    let (sh, ch) = sin_cos_small(half);
                    // Chord of a sub-arc: sub·sin(h)/h.
                    let chord = if half.abs() < 1e-6 {
                        sub * (1.0 - half * half / 6.0)
                    } else {
                        sub * sh / half
                    };
                    let (qx, qy) = (ch * ch - sh * sh, 2.0 * sh * ch);
                    for _ in 0..k {
                        let (mx, my) = (dx * ch - dy * sh, dx * sh + dy * ch);
                        rx[j] = px + 0.5 * chord * mx;
                        ry[j] = py + 0.5 * chord * my;
                        tx[j] = mx;
                        ty[j] = my;
                        psi_m += mass[j] * (psi + half);
                        px += chord * mx;
                        py += chord * my;
                        (dx, dy) = (dx * qx - dy * qy, dx * qy + dy * qx);
                        psi += 2.0 * half;
                        j += 1;
                    }
                    self.markers_b[2 * idx] = Point2::new(px, py);
                }
            }
        }

        // Body frame: centre of mass, mean tangent angle.
        let m_tot = self.total_mass;
        let (mut cx, mut cy) = (0.0, 0.0);
        for i in 0..j {
            cx += mass[i] * rx[i];
            cy += mass[i] * ry[i];
        }
        cx /= m_tot;
        cy /= m_tot;
        let (s, c) = sin_cos_small(psi_m / m_tot);
        let rot = |x: f64, y: f64| (c * x + s * y, -s * x + c * y);
        let f = &self.params.friction;
        let (mu_n, dmu) = (f.mu_n, f.mu_t - f.mu_n);
        let mut inertia = self.own_inertia;
        let mut h = 0.0;
        for i in 0..j {
            let (x, y) = rot(rx[i] - cx, ry[i] - cy);
            let (t_x, t_y) = rot(tx[i], ty[i]);
            sx[i] = (x - self.rx[i]) * inv_dt;
            sy[i] = (y - self.ry[i]) * inv_dt;
            (self.rx[i], self.ry[i]) = (x, y);
            (self.tx[i], self.ty[i]) = (t_x, t_y);
            axx[i] = mu_n + dmu * t_x * t_x;
            axy[i] = dmu * t_x * t_y;
            ayy[i] = mu_n + dmu * t_y * t_y;
            inertia += mass[i] * (x * x + y * y);
            h += mass[i] * (x * sy[i] - y * sx[i]);
        }
        self.inertia = inertia;
        self.shape_h = h;
        for m in self.markers_b.iter_mut().take(2 * n) {
            (m.x, m.y) = rot(m.x - cx, m.y - cy);
        }
    }

    /// Backward-Euler Newton–Euler step of the body frame under friction.
    fn solve_body(&mut self, dt: f64) {
        let f = &self.params.friction;
        let eps2 = f.v_reg_m_s * f.v_reg_m_s;
        let npts = self.npts;
        let inv_dt = 1.0 / dt;
        // Solve in the frame the body will have at the end of the step (predicted).
        let (st, ct) = (self.theta + dt * self.omega).sin_cos();
        let v0x = ct * self.vel.x + st * self.vel.y;
        let v0y = -st * self.vel.x + ct * self.vel.y;

        let (inertia, h) = (self.inertia, self.shape_h);
        let Scratch {
            sx,
            sy,
            axx: axx_,
            axy: axy_,
            ayy: ayy_,
            ..
        } = &self.scratch;
        let mdt = self.total_mass * inv_dt;
        let jdt = inertia * inv_dt;
        // Linear extrapolation of the velocity as the Newton start.
        let gx = 2.0 * self.vel.x - self.vel_prev.x;
        let gy = 2.0 * self.vel.y - self.vel_prev.y;
        let (mut vx, mut vy, mut w) = (
            ct * gx + st * gy,
            -st * gx + ct * gy,
            2.0 * self.omega - self.omega_prev,
        );
        let tol = self.params.integrator.tolerance_m_s;
        // Angular updates count as velocities at the radius of gyration.
        let gyration = (inertia / self.total_mass).sqrt();
        let v_reg = f.v_reg_m_s;
        // Equal-length slices let the compiler drop bounds checks in the hot loop.
        let (rx, ry, normal) = (&self.rx[..npts], &self.ry[..npts], &self.normal[..npts]);
        let (sx, sy) = (&sx[..npts], &sy[..npts]);
        let (axx_, axy_, ayy_) = (&axx_[..npts], &axy_[..npts], &ayy_[..npts]);
        for _ in 0..self.params.integrator.max_newton_iterations {
            self.newton_iterations += 1;
            let (mut fx, mut fy, mut tq) = (0.0, 0.0, 0.0);
            // Jacobian of −ΣF, −ΣM with respect to (vx, vy, w).
            let (mut j00, mut j01, mut j02) = (0.0, 0.0, 0.0);
            let (mut j10, mut j11, mut j12) = (0.0, 0.0, 0.0);
            let (mut j20, mut j21, mut j22) = (0.0, 0.0, 0.0);
            for i in 0..npts {
                let (rxi, ryi) = (rx[i], ry[i]);
                let ux = vx - w * ryi + sx[i];
                let uy = vy + w * rxi + sy[i];
                // Friction tensor A = μ_n I + (μ_t − μ_n) t tᵀ (precomputed), a = A u.
                let (axx, axy, ayy) = (axx_[i], axy_[i], ayy_[i]);
                let ax = axx * ux + axy * uy;
                let ay = axy * ux + ayy * uy;
                let inv_s = 1.0 / (ux * ux + uy * uy + eps2).sqrt();
                let c = normal[i] * inv_s;
                // Regularised anisotropic Coulomb: F = −N A u / sqrt(|u|² + v_reg²).
                let fxi = -c * ax;
                let fyi = -c * ay;
                fx += fxi;
                fy += fyi;
                tq += rxi * fyi - ryi * fxi;
                // −dF/du = c (A − a uᵀ/s²).
                let k = c * inv_s * inv_s;
                let (cax, cay) = (k * ax, k * ay);
                let d00 = c * axx - cax * ux;
                let d01 = c * axy - cax * uy;
                let d10 = c * axy - cay * ux;
                let d11 = c * ayy - cay * uy;
                // du/dw = p = (−ry, rx); torque = p·F.
                let (p0, p1) = (-ryi, rxi);
                j00 += d00;
                j01 += d01;
                j02 += d00 * p0 + d01 * p1;
                j10 += d10;
                j11 += d11;
                j12 += d10 * p0 + d11 * p1;
                let q0 = p0 * d00 + p1 * d10;
                let q1 = p0 * d01 + p1 * d11;
                j20 += q0;
                j21 += q1;
                j22 += q0 * p0 + q1 * p1;
            }
            // Residual of M dv/dt = ΣF, dL/dt = ΣM (L = Jω + h).
            let r0 = mdt * (vx - v0x) - fx;
            let r1 = mdt * (vy - v0y) - fy;
            let r2 = jdt * w + h * inv_dt - self.ang_mom * inv_dt - tq;
            j00 += mdt;
            j11 += mdt;
            j22 += jdt;
            let Some(d) = solve3(
                Matrix3::new(j00, j01, j02, j10, j11, j12, j20, j21, j22),
                Vector3::new(-r0, -r1, -r2),
            ) else {
                break;
            };
            let (d0, d1, d2) = (d.x, d.y, d.z);
            vx += d0;
            vy += d1;
            w += d2;
            // Newton converges quadratically; the friction's velocity scale is v_reg,
            // so the error left after an update δ is about δ²/v_reg.
            let dv = d0.abs().max(d1.abs()).max(d2.abs() * gyration);
            if dv * dv < tol * v_reg {
                break;
            }
        }
        self.vel_prev = self.vel;
        self.omega_prev = self.omega;
        self.vel = Vector2::new(ct * vx - st * vy, st * vx + ct * vy);
        self.omega = w;
        self.theta = wrap_angle(self.theta + dt * w);
        self.pos.x += dt * self.vel.x;
        self.pos.y += dt * self.vel.y;
        self.ang_mom = inertia * w + h;
    }

    // ----- accessors -------------------------------------------------------

    pub fn params(&self) -> &SimParams {
        &self.params
    }

    /// Number of modules.
    pub fn modules(&self) -> usize {
        self.n
    }

    /// Sim time [s].
    pub fn time(&self) -> f64 {
        self.t
    }

    /// Centroid pose in the world.
    pub fn pose(&self) -> Pose {
        Pose {
            x: self.pos.x,
            y: self.pos.y,
            theta: self.theta,
        }
    }

    /// Centroid velocity in the world [m/s] and yaw rate [rad/s].
    pub fn velocity(&self) -> (Vector2, f64) {
        (self.vel, self.omega)
    }

    /// True bend angle of each module, head to tail [rad] (κ·arc).
    pub fn bend_angles(&self) -> [f64; MAX_MODULES] {
        let mut a = [0.0; MAX_MODULES];
        for (a, m) in a.iter_mut().zip(self.modules.iter()).take(self.n) {
            *a = m.bend;
        }
        a
    }

    /// True curvature of each module, head to tail [1/m].
    pub fn curvatures(&self) -> [f64; MAX_MODULES] {
        let mut k = self.bend_angles();
        for k in k.iter_mut() {
            *k /= self.params.body.module_arc_m;
        }
        k
    }

    /// Chamber pressures (A, B) per module [kPa gauge].
    pub fn pressures_kpa(&self) -> [(f64, f64); MAX_MODULES] {
        let ps = self.params.actuator.supply_pressure_kpa;
        let mut out = [(0.0, 0.0); MAX_MODULES];
        for (o, m) in out.iter_mut().zip(self.modules.iter()).take(self.n) {
            *o = (m.a.p * ps, m.b.p * ps);
        }
        out
    }

    /// The gait evaluated at the last step: duties, valve states, half-period
    /// and period counters (all vented if the dead man tripped).
    pub fn gait_output(&self) -> &GaitOutput {
        &self.out
    }

    /// Valve PWM duties (A, B) per module applied at the last step.
    pub fn valve_duties(&self) -> [(f32, f32); MAX_MODULES] {
        let mut out = [(0.0, 0.0); MAX_MODULES];
        for (o, d) in out.iter_mut().zip(self.out.drive.iter()).take(self.n) {
            *o = (d.duty_a, d.duty_b);
        }
        out
    }

    /// True when no valid enabled command arrived within the dead-man time.
    /// Always false while the valves are driven from outside ([`Sim::set_valve_duties`]).
    pub fn deadman_tripped(&self) -> bool {
        self.external.is_none() && self.t - self.last_cmd > self.params.safety.deadman_s
    }

    /// Fabrication factors (A, B) of module `i`, `None` past the last module.
    pub fn variation(&self, i: usize) -> Option<(ChamberVariation, ChamberVariation)> {
        (i < self.n).then(|| (self.modules[i].a.var, self.modules[i].b.var))
    }

    /// The Hall curve of every module (the sensing service inverts it).
    pub fn calibration(&self) -> &HallCalibration {
        &self.params.sensors.hall
    }

    /// Noisy raw curvature readings now.
    pub fn sample_sensors(&mut self) -> SensorSample {
        let cal = self.params.sensors.hall;
        let sigma = self.params.sensors.angle_noise_rad;
        let mut raw = [0u16; MAX_MODULES];
        for (r, m) in raw.iter_mut().zip(self.modules.iter()).take(self.n) {
            let angle = m.bend + sigma * gauss(&mut self.noise);
            *r = cal.quantise(cal.counts_from_angle(angle));
        }
        SensorSample {
            t: self.t,
            modules: self.n,
            raw,
        }
    }

    /// Exact marker positions in the world (both ends of every module).
    pub fn markers(&self) -> MocapFrame {
        let (s, c) = self.theta.sin_cos();
        let mut points = [Point2::origin(); MAX_MARKERS];
        for (p, b) in points
            .iter_mut()
            .zip(self.markers_b.iter())
            .take(2 * self.n)
        {
            *p = Point2::new(
                self.pos.x + c * b.x - s * b.y,
                self.pos.y + s * b.x + c * b.y,
            );
        }
        MocapFrame {
            t: self.t,
            count: 2 * self.n,
            points,
        }
    }

    /// Motion-capture frame with marker noise.
    pub fn mocap_frame(&mut self) -> MocapFrame {
        let mut f = self.markers();
        let sigma = self.params.sensors.marker_noise_m;
        for p in f.points.iter_mut().take(f.count) {
            p.x += sigma * gauss(&mut self.noise);
            p.y += sigma * gauss(&mut self.noise);
        }
        f
    }

    /// World positions of every mass point, tail to head (for footprints).
    pub fn body_points(&self) -> impl Iterator<Item = Point2> + '_ {
        let (s, c) = self.theta.sin_cos();
        (0..self.npts).map(move |i| {
            Point2::new(
                self.pos.x + c * self.rx[i] - s * self.ry[i],
                self.pos.y + s * self.rx[i] + c * self.ry[i],
            )
        })
    }

    /// Mean Newton iterations per step so far (solver cost diagnostics).
    pub fn mean_newton_iterations(&self) -> f64 {
        if self.steps == 0 {
            0.0
        } else {
            self.newton_iterations as f64 / self.steps as f64
        }
    }
}

/// `(sin x, cos x)`: Taylor series for the small angles of the shape walk
/// (|x| < 0.3: error < 1e-13), the library call otherwise. Saves ~10 % of a step.
fn sin_cos_small(x: f64) -> (f64, f64) {
    if x.abs() < 0.3 {
        let x2 = x * x;
        let s = x * (1.0 - x2 / 6.0 * (1.0 - x2 / 20.0 * (1.0 - x2 / 42.0 * (1.0 - x2 / 72.0))));
        let c = 1.0
            - x2 / 2.0
                * (1.0 - x2 / 12.0 * (1.0 - x2 / 30.0 * (1.0 - x2 / 56.0 * (1.0 - x2 / 90.0))));
        (s, c)
    } else {
        x.sin_cos()
    }
}

/// `MIN_STEP_S ≤ dt ≤ MAX_STEP_S` (the lower bound keeps 1/dt and loop counts sane).
fn step_ok(dt: f64) -> bool {
    dt.is_finite() && (MIN_STEP_S..=MAX_STEP_S * (1.0 + 1e-9)).contains(&dt)
}

/// `1 − e^{−x}` for `x ≥ 0`; a short series for the small arguments a
/// millisecond step gives (x < 0.1: relative error < 2e-8), `expm1` otherwise.
fn one_minus_exp_neg(x: f64) -> f64 {
    if x < 0.1 {
        x * (1.0 - x * (0.5 - x * (1.0 / 6.0 - x * (1.0 / 24.0 - x * (1.0 / 120.0)))))
    } else {
        -(-x).exp_m1()
    }
}

/// Standard normal deviate (Box–Muller).
fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn series_exp_accurate() {
        for k in 0..=2000 {
            let x = k as f64 * 1e-4;
            let exact = -(-x).exp_m1();
            assert!(
                (one_minus_exp_neg(x) - exact).abs() <= 2e-8 * exact.max(1e-300),
                "{x}"
            );
        }
    }

    #[test]
    fn small_sin_cos_accurate() {
        for k in -400..=400 {
            let x = k as f64 * 1e-3;
            let (s, c) = sin_cos_small(x);
            assert!(
                (s - x.sin()).abs() < 1e-13 && (c - x.cos()).abs() < 1e-13,
                "{x}"
            );
        }
    }

    #[test]
    fn wrap_range() {
        for a in [-10.0, -3.2, -std::f64::consts::PI, 0.0, 3.0, 3.2, 10.0] {
            let w = wrap_angle(a);
            assert!(w > -std::f64::consts::PI && w <= std::f64::consts::PI);
            assert!(
                ((w - a) / std::f64::consts::TAU).round() * std::f64::consts::TAU - (w - a) < 1e-12
            );
        }
    }

    #[test]
    fn straight_body_geometry() {
        let sim = Sim::new(SimParams::default(), 1).unwrap();
        let f = sim.markers();
        // Straight snake: markers on the x axis; head end of module 0 is the
        // frontmost marker, 0.57 m body centred on the centroid.
        assert_eq!(f.count, 8);
        for p in &f.points[..8] {
            assert!(p.y.abs() < 1e-12);
        }
        assert!((f.points[0].x - (0.57 / 2.0 - 0.04)).abs() < 1e-9);
        assert!((f.points[7].x - (-0.57 / 2.0 + 0.04)).abs() < 1e-9);
        assert!((f.points[0].x - f.points[1].x - 0.10).abs() < 1e-9);
    }

    #[test]
    fn step_limits() {
        let mut sim = Sim::new(SimParams::default(), 1).unwrap();
        assert!(matches!(sim.step(0.002), Err(SimError::Step(_))));
        assert!(sim.step(f64::NAN).is_err());
        assert!(sim.step(-1e-4).is_err());
        assert!(sim.step(1e-3).is_ok());
    }

    #[test]
    fn bend_sign_matches_chamber() {
        // A positive half-period pressurises chamber A and bends the head module left (κ > 0).
        let p = SimParams {
            variation: crate::VariationParams::none(),
            ..SimParams::default()
        };
        let mut sim = Sim::new(p, 1).unwrap();
        let mut g = GaitParams::bang_bang(4, 0.0, 0.0);
        g.steering_offset = 0.5; // sin(0)+0.5 > 0: every module positive
        for _ in 0..1000 {
            sim.set_command(g, sim.time()).unwrap();
            sim.step(1e-3).unwrap();
        }
        let b = sim.bend_angles();
        assert!(b[..4].iter().all(|&x| x > 0.5), "{b:?}");
        // Walking tail -> head along the markers must turn counter-clockwise.
        let f = sim.markers();
        let seq: Vec<Point2> = f.points[..8].iter().rev().copied().collect();
        for w in seq.windows(3) {
            let (a, b) = (
                (w[1].x - w[0].x, w[1].y - w[0].y),
                (w[2].x - w[1].x, w[2].y - w[1].y),
            );
            assert!(a.0 * b.1 - a.1 * b.0 > 0.0);
        }
    }
}
