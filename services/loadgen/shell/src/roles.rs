//! `source` and `echo`: the link and the controller chain of a load-test pipeline, on the
//! runtime's shell and ports like every role, for any number of snakes in one process.

use anyhow::{Context, Result, bail};
use hdrhistogram::Histogram;
use iceoryx2::prelude::PortFactory as _;
use srs_loadgen::payload::LoadPayload;
use srs_loadgen::report::{
    Answers, EchoReport, Load, Received, Sent, SourceReport, TapReport, TapStream,
};
use srs_loadgen::{
    Answer, OriginRing, Percentiles, Schedule, classify, gait_sample, histogram, record, self_usage,
};
use srs_runtime::msgs::{GaitCommand, MAX_MODULES, Message, SnakeState, type_name_of};
use srs_runtime::{CommonArgs, Flow, Pub, Shell, Sub, SubStats, now_ns, open_pubsub};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// After the last telemetry, commands are awaited until every snake's last sample is answered,
/// or none came for this long (the answer to a lost sample never comes) …
const QUIET: Duration = Duration::from_secs(1);
/// … but no longer than this.
const DRAIN_MAX: Duration = Duration::from_secs(5);
/// Time between finding the peers and the first sample, for their loops to settle.
const SETTLE: Duration = Duration::from_millis(20);

#[derive(Debug, Clone)]
pub struct SourceOpts {
    pub rate: f64,
    pub duration: Option<f64>,
    pub modules: usize,
    pub snakes: u16,
    pub spread: bool,
    pub wait_for_peers: bool,
    pub peer_timeout: f64,
    pub report: Option<PathBuf>,
    /// Subscribe to every snake's state too, for the hops inside the controller chain.
    pub tap_state: bool,
    /// Telemetry of a snake following its gait instead of a still one (`Telemetry` only).
    pub gait: bool,
}

/// Recent (origin, time) pairs kept per snake by the tap: at 1 kHz, half a second.
const RING: usize = 512;

/// The gait `--gait` telemetry follows: pid.toml's frequency, amplitude and phase delay.
const GAIT_HZ: f64 = 1.0;
const GAIT_AMPLITUDE: f64 = 0.65;
const GAIT_PHASE_DELAY: f64 = core::f64::consts::TAU / 3.0;

/// Snakes `base`, `base + 1`, … of a process that serves `n`.
pub fn snake_ids(base: u16, n: u16) -> Result<Vec<u16>> {
    if n == 0 {
        bail!("--snakes must be at least 1");
    }
    (0..n)
        .map(|k| base.checked_add(k))
        .collect::<Option<Vec<_>>>()
        .with_context(|| format!("--snake {base} + --snakes {n} runs past snake 65535"))
}

fn received(topic: String, s: SubStats, corrupt: u64) -> Received {
    Received {
        topic,
        received: s.received,
        lost: s.lost,
        duplicated: s.duplicated,
        out_of_order: s.out_of_order,
        publishers: s.publishers,
        corrupt,
    }
}

enum Phase {
    /// Until every telemetry topic has a subscriber and every command topic a publisher (and,
    /// with the tap, every state topic a publisher).
    Waiting(Instant),
    Sending,
    /// The last telemetry went out; the last commands may still come.
    Draining {
        since: Instant,
    },
    /// A source without `--duration` never gets here.
    Done,
}

/// The passive tap of `source --tap-state`: a subscriber on each snake's state beside the link,
/// publishing nothing, that matches states with the telemetry they came from and commands with
/// their states by origin. It wakes the link once more per sample (its listener), so that the
/// arrival of a state is timed when it happens.
struct Tap {
    states: Vec<Sub<SnakeState>>,
    /// Per snake: (origin, when the link's send of it returned) of recent telemetry …
    published: Vec<OriginRing>,
    /// … and (origin, state header stamp) of recent states.
    stamped: Vec<OriginRing>,
    /// Per snake: newest origin seen in a state.
    seen: Vec<u64>,
    streams: Vec<TapStream>,
    intended_to_state: Histogram<u64>,
    telemetry_to_state: Histogram<u64>,
    state_to_command: Histogram<u64>,
}

impl Tap {
    fn open(shell: &mut Shell, snakes: &[u16]) -> Result<Self> {
        let n = snakes.len();
        Ok(Self {
            states: snakes
                .iter()
                .map(|&s| shell.subscriber_for::<SnakeState>(s))
                .collect::<Result<_, _>>()?,
            published: (0..n).map(|_| OriginRing::new(RING)).collect(),
            stamped: (0..n).map(|_| OriginRing::new(RING)).collect(),
            seen: vec![0; n],
            streams: snakes
                .iter()
                .map(|&s| TapStream {
                    topic: SnakeState::TOPIC.service_name(s),
                    ..TapStream::default()
                })
                .collect(),
            intended_to_state: histogram(),
            telemetry_to_state: histogram(),
            state_to_command: histogram(),
        })
    }

    fn published(&mut self, k: usize, origin: u64, t_ns: u64) {
        self.published[k].push(origin, t_ns);
    }

    /// Takes the states of snake `k` that arrived.
    fn drain(&mut self, k: usize, schedule: Option<&Schedule>) -> Result<()> {
        while let Some(s) = self.states[k].recv_ref()? {
            let now = now_ns();
            let h = *s.header();
            let st = &mut self.streams[k];
            st.seq.see(h.seq);
            if !(schedule.is_some_and(|sc| sc.is_intended(h.origin_ns))
                && h.origin_ns > self.seen[k])
            {
                st.other += 1;
                continue;
            }
            self.seen[k] = h.origin_ns;
            st.origins += 1;
            record(&mut self.intended_to_state, h.origin_ns, now);
            match self.published[k].find(h.origin_ns) {
                Some(t) => record(&mut self.telemetry_to_state, t, h.stamp_ns),
                None => st.unmatched_telemetry += 1,
            }
            self.stamped[k].push(h.origin_ns, h.stamp_ns);
        }
        Ok(())
    }

    /// A command that answers `origin` first, stamped `stamp_ns` by the controller.
    fn answered(
        &mut self,
        k: usize,
        origin: u64,
        stamp_ns: u64,
        schedule: Option<&Schedule>,
    ) -> Result<()> {
        // Its state may have come after the tap last looked.
        if self.stamped[k].find(origin).is_none() {
            self.drain(k, schedule)?;
        }
        match self.stamped[k].find(origin) {
            Some(t) => record(&mut self.state_to_command, t, stamp_ns),
            None => self.streams[k].unmatched_state += 1,
        }
        Ok(())
    }

    fn report(&self, snakes: &[u16]) -> TapReport {
        TapReport {
            received: snakes
                .iter()
                .zip(&self.states)
                .map(|(&s, sub)| received(SnakeState::TOPIC.service_name(s), sub.stats(), 0))
                .collect(),
            streams: self.streams.clone(),
            intended_to_state: Percentiles::of(&self.intended_to_state),
            telemetry_to_state: Percentiles::of(&self.telemetry_to_state),
            state_to_command: Percentiles::of(&self.state_to_command),
        }
    }
}

/// Publishes telemetry of `M` for every snake on an open-loop schedule and times the commands
/// that answer it.
pub fn source<M: LoadPayload>(common: &CommonArgs, o: &SourceOpts) -> Result<()> {
    let snakes = snake_ids(common.snake, o.snakes)?;
    let count = match o.duration {
        Some(d) if !(d.is_finite() && d > 0.0) => bail!("--duration {d}: must be positive"),
        Some(d) => Some(((d * o.rate).round() as u64).max(1)),
        None => None,
    };
    if o.gait && !M::HAS_GAIT {
        bail!(
            "--gait needs the real telemetry (--payload telemetry), not {}",
            type_name_of::<M>()
        );
    }
    // Checks the rate before any port exists.
    Schedule::new(0, o.rate).map_err(anyhow::Error::msg)?;
    let mut shell = Shell::new("link", "loadgen", common)?;
    let mut telemetry = snakes
        .iter()
        .map(|&s| shell.publisher_for::<M>(s))
        .collect::<Result<Vec<Pub<M>>, _>>()?;
    let mut commands = snakes
        .iter()
        .map(|&s| shell.subscriber_for::<GaitCommand>(s))
        .collect::<Result<Vec<Sub<GaitCommand>>, _>>()?;
    let mut tap = if o.tap_state {
        Some(Tap::open(&mut shell, &snakes)?)
    } else {
        None
    };
    let peers = if o.wait_for_peers {
        snakes
            .iter()
            .map(|&s| {
                Ok((
                    open_pubsub::<M>(shell.node(), s)?,
                    open_pubsub::<GaitCommand>(shell.node(), s)?,
                    // With the tap, sensing's state publisher must exist too.
                    match tap {
                        Some(_) => Some(open_pubsub::<SnakeState>(shell.node(), s)?),
                        None => None,
                    },
                ))
            })
            .collect::<Result<Vec<_>>>()?
    } else {
        Vec::new()
    };
    let template = M::template(common.snake, o.modules)?;
    let (mut lag, mut e2e, mut hop) = (histogram(), histogram(), histogram());
    let mut e2e_published = histogram();
    let (mut start_ns, mut end_ns, mut waited) = (0u64, 0u64, 0.0f64);
    // Of the last command that answered an origin first: a controller that also ticks at its
    // own rate never falls quiet, so only answers count.
    let mut last_answer = Instant::now();
    // Per snake: intended time of the last telemetry sent, and the latest origin answered.
    let mut last_sent = vec![0u64; snakes.len()];
    // Per snake: publish time of the recent telemetry, by origin.
    let mut sent_at: Vec<OriginRing> = (0..snakes.len()).map(|_| OriginRing::new(RING)).collect();
    let mut answered = vec![0u64; snakes.len()];
    let mut answers: Vec<Answers> = snakes
        .iter()
        .map(|&s| Answers {
            topic: GaitCommand::TOPIC.service_name(s),
            ..Answers::default()
        })
        .collect();
    // Empty until sending begins; kept after the last sample to recognise its origins.
    let mut scheds: Vec<Schedule> = Vec::new();
    let mut phase = Phase::Waiting(Instant::now());
    let n = snakes.len() as u64;
    shell.run(|ctx| {
        if let Phase::Waiting(since) = phase {
            let missing = peers.iter().zip(&snakes).find_map(|((t, c, st), s)| {
                if t.dynamic_config().number_of_subscribers() == 0 {
                    Some(M::TOPIC.service_name(*s))
                } else if c.dynamic_config().number_of_publishers() == 0 {
                    Some(GaitCommand::TOPIC.service_name(*s))
                } else if st
                    .as_ref()
                    .is_some_and(|st| st.dynamic_config().number_of_publishers() == 0)
                {
                    Some(SnakeState::TOPIC.service_name(*s))
                } else {
                    None
                }
            });
            match missing {
                Some(topic) if since.elapsed().as_secs_f64() > o.peer_timeout => bail!(
                    "no peer on {topic} after {} s (is the relay running in prefix {:?}?)",
                    o.peer_timeout,
                    common.prefix
                ),
                Some(_) => {
                    ctx.wake_at(ctx.now + Duration::from_millis(10));
                }
                None => {
                    waited = since.elapsed().as_secs_f64();
                    start_ns = now_ns() + SETTLE.as_nanos() as u64;
                    scheds = (0..n)
                        .map(|k| {
                            let s = Schedule::new(start_ns, o.rate).map_err(anyhow::Error::msg)?;
                            let s = if o.spread { s.spread(k, n) } else { s };
                            Ok(match count {
                                Some(c) => s.with_limit(c),
                                None => s,
                            })
                        })
                        .collect::<Result<Vec<_>>>()?;
                    end_ns = scheds.iter().filter_map(|s| s.last_ns()).max().unwrap_or(0);
                    tracing::info!(snakes = n, rate_hz = o.rate, samples = ?count, waited_s = waited,
                        payload = type_name_of::<M>(), tap = o.tap_state, "sending");
                    phase = Phase::Sending;
                }
            }
        }
        if let Phase::Sending = phase {
            let now = now_ns();
            for (k, s) in scheds.iter_mut().enumerate() {
                for due in s.due(now) {
                    // The publish stamp is taken inside, just before the sample goes out.
                    telemetry[k].send_in_place(|m| {
                        m.fill(&template, due);
                        if o.gait {
                            // A snake following its gait: the gait clock runs and the
                            // on-board angles bend, so sensing measures periods and
                            // amplitudes and the controller tracks real errors.
                            let t_s = due.saturating_sub(start_ns) as f64 * 1e-9;
                            let (phase, angle) = gait_sample(
                                t_s,
                                m.modules(),
                                GAIT_HZ,
                                GAIT_AMPLITUDE,
                                GAIT_PHASE_DELAY,
                            );
                            m.follow_gait(phase, &angle);
                        }
                    })?;
                    let sent = now_ns();
                    record(&mut lag, due, sent);
                    last_sent[k] = due;
                    sent_at[k].push(due, sent);
                    if let Some(tap) = &mut tap {
                        tap.published(k, due, sent);
                    }
                }
            }
            match scheds.iter().filter(|s| !s.done()).map(|s| s.next_due()).min() {
                Some(next) => {
                    let wait = next.saturating_sub(now_ns());
                    ctx.wake_at(Instant::now() + Duration::from_nanos(wait));
                }
                None => phase = Phase::Draining { since: ctx.now },
            }
        }
        for (k, c) in commands.iter_mut().enumerate() {
            if let Some(tap) = &mut tap
                && ctx.has_news(&tap.states[k])
            {
                tap.drain(k, scheds.get(k))?;
            }
            if !ctx.has_news(c) {
                continue;
            }
            while let Some(m) = c.recv_ref()? {
                let now = now_ns();
                let h = *m.header();
                answers[k].seq.see(h.seq);
                match classify(h.origin_ns, answered[k], scheds.get(k)) {
                    Answer::First => {
                        record(&mut e2e, h.origin_ns, now);
                        record(&mut hop, h.stamp_ns, now);
                        if let Some(t) = sent_at[k].find(h.origin_ns) {
                            record(&mut e2e_published, t, now);
                        }
                        answered[k] = h.origin_ns;
                        answers[k].answered += 1;
                        last_answer = Instant::now();
                        if let Some(tap) = &mut tap {
                            tap.answered(k, h.origin_ns, h.stamp_ns, scheds.get(k))?;
                        }
                    }
                    Answer::Repeat => answers[k].repeated += 1,
                    Answer::Foreign => answers[k].foreign += 1,
                }
            }
        }
        if let Phase::Draining { since } = phase {
            let all_answered = answered.iter().zip(&last_sent).all(|(a, s)| a >= s);
            if all_answered || last_answer.elapsed() >= QUIET || since.elapsed() >= DRAIN_MAX {
                phase = Phase::Done;
                return Ok(Flow::Stop);
            }
            ctx.wake_at(ctx.now + Duration::from_millis(10));
        }
        Ok(Flow::Continue)
    })?;
    if !matches!(phase, Phase::Done) && o.duration.is_some() {
        tracing::warn!("stopped before the schedule ran out; the report covers what was sent");
    }
    if let Some(tap) = &mut tap {
        // A state that came after the last pass looked.
        for k in 0..snakes.len() {
            tap.drain(k, scheds.get(k))?;
        }
    }
    crate::write_report(
        &o.report,
        &SourceReport {
            load: Load {
                streams: n,
                rate_hz: o.rate,
                payload_bytes: core::mem::size_of::<M>(),
                payload_type: type_name_of::<M>().to_owned(),
                wait: common.wait.as_str().to_owned(),
                poll_interval_us: common.poll_interval_us,
                spread: o.spread,
                start_ns,
                end_ns,
            },
            sent: snakes
                .iter()
                .zip(&telemetry)
                .map(|(&s, p)| Sent {
                    topic: M::TOPIC.service_name(s),
                    sent: p.seq(),
                })
                .collect(),
            received: snakes
                .iter()
                .zip(&commands)
                .map(|(&s, c)| received(GaitCommand::TOPIC.service_name(s), c.stats(), 0))
                .collect(),
            send_lag: Percentiles::of(&lag),
            end_to_end: Percentiles::of(&e2e),
            end_to_end_published: Percentiles::of(&e2e_published),
            hop: Percentiles::of(&hop),
            waited_for_peers_s: waited,
            usage: self_usage(),
            answers,
            tap: tap.map(|t| t.report(&snakes)),
        },
    )
}

#[derive(Debug, Clone)]
pub struct EchoOpts {
    pub snakes: u16,
    pub report: Option<PathBuf>,
}

/// Answers every telemetry sample of `M` with a gait command carrying its origin stamp.
pub fn echo<M: LoadPayload>(common: &CommonArgs, o: &EchoOpts) -> Result<()> {
    let snakes = snake_ids(common.snake, o.snakes)?;
    let mut shell = Shell::new("controller", "echo", common)?;
    let mut telemetry = snakes
        .iter()
        .map(|&s| shell.subscriber_for::<M>(s))
        .collect::<Result<Vec<Sub<M>>, _>>()?;
    let mut commands = snakes
        .iter()
        .map(|&s| shell.publisher_for::<GaitCommand>(s))
        .collect::<Result<Vec<Pub<GaitCommand>>, _>>()?;
    let mut corrupt = vec![0u64; snakes.len()];
    let (mut hop, mut transport) = (histogram(), histogram());
    shell.run(|ctx| {
        for (k, sub) in telemetry.iter_mut().enumerate() {
            // Only the snakes whose telemetry woke this pass: O(arrivals), not O(snakes).
            if !ctx.has_news(sub) {
                continue;
            }
            // In place in shared memory: the relay reads the header and the tail, never copies.
            while let Some(t) = sub.recv_ref()? {
                let now = now_ns();
                record(&mut hop, t.header().origin_ns, now);
                record(&mut transport, t.header().stamp_ns, now);
                if !t.intact() {
                    corrupt[k] += 1;
                }
                match GaitCommand::new(snakes[k], t.modules()) {
                    Ok(mut c) => {
                        c.header.origin_ns = t.header().origin_ns;
                        commands[k].send(c)?;
                    }
                    Err(e) => ctx.report_error(&anyhow::Error::new(e).context(format!(
                        "telemetry of snake {} claims {} modules (at most {MAX_MODULES})",
                        snakes[k],
                        t.modules()
                    ))),
                }
            }
        }
        Ok(Flow::Continue)
    })?;
    crate::write_report(
        &o.report,
        &EchoReport {
            wait: common.wait.as_str().to_owned(),
            received: snakes
                .iter()
                .zip(&telemetry)
                .zip(&corrupt)
                .map(|((&s, t), &c)| received(M::TOPIC.service_name(s), t.stats(), c))
                .collect(),
            sent: snakes
                .iter()
                .zip(&commands)
                .map(|(&s, p)| Sent {
                    topic: GaitCommand::TOPIC.service_name(s),
                    sent: p.seq(),
                })
                .collect(),
            hop: Percentiles::of(&hop),
            hop_transport: Percentiles::of(&transport),
            usage: self_usage(),
        },
    )
}
