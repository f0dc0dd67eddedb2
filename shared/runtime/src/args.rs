use clap::{Args, ValueEnum};
use std::path::PathBuf;
use std::time::Duration;

/// Arguments every role binary takes (flatten into the binary's own `clap::Parser`).
#[derive(Debug, Clone, Args)]
pub struct CommonArgs {
    /// Which snake this process serves.
    #[arg(long, default_value_t = 0, env = "SRS_SNAKE")]
    pub snake: u16,
    /// iceoryx2 `global.prefix`: processes see each other only within one prefix. It also names
    /// the run directory, so it is checked first (letters, digits, `_`, `-`, `.`; ≤ 64 bytes).
    #[arg(long, default_value = "srs_", env = "SRS_PREFIX", value_parser = crate::prefix::parse_prefix)]
    pub prefix: String,
    /// Role configuration file (TOML).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Log line format on stderr; the level comes from RUST_LOG (default info).
    #[arg(long, value_enum, default_value_t = LogFormat::Text, env = "SRS_LOG_FORMAT")]
    pub log_format: LogFormat,
    /// How the receive loop waits for messages.
    #[arg(long, value_enum, default_value_t = WaitMode::Event, env = "SRS_WAIT")]
    pub wait: WaitMode,
    /// Sleep between polling passes in `--wait poll`, µs; 0 spins.
    #[arg(long, default_value_t = 200, env = "SRS_POLL_INTERVAL_US")]
    pub poll_interval_us: u64,
    /// Header stamps: `monotonic` (CLOCK_MONOTONIC at publish) or `source` (the stamp of the
    /// input a message was computed from: the sim clock in a faster-than-real-time run).
    #[arg(long, value_enum, default_value_t = ClockMode::Monotonic, env = "SRS_CLOCK")]
    pub clock: ClockMode,
}

/// What header stamps mean in a pipeline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ClockMode {
    Monotonic,
    Source,
}

impl ClockMode {
    pub fn as_str(self) -> &'static str {
        match self {
            ClockMode::Monotonic => "monotonic",
            ClockMode::Source => "source",
        }
    }
}

impl CommonArgs {
    pub fn poll_interval(&self) -> Duration {
        Duration::from_micros(self.poll_interval_us)
    }

    /// The stamp for a message computed from an input stamped `input_ns`.
    pub fn stamp_for(&self, input_ns: u64) -> u64 {
        match self.clock {
            ClockMode::Monotonic => crate::clock::now_ns(),
            ClockMode::Source => input_ns,
        }
    }

    /// The same settings as command-line arguments, for starting child processes.
    pub fn to_args(&self) -> Vec<String> {
        let mut v = vec![
            "--snake".into(),
            self.snake.to_string(),
            "--prefix".into(),
            self.prefix.clone(),
            "--log-format".into(),
            self.log_format.as_str().into(),
            "--wait".into(),
            self.wait.as_str().into(),
            "--poll-interval-us".into(),
            self.poll_interval_us.to_string(),
            "--clock".into(),
            self.clock.as_str().into(),
        ];
        if let Some(c) = &self.config {
            v.push("--config".into());
            v.push(c.display().to_string());
        }
        v
    }
}

impl Default for CommonArgs {
    fn default() -> Self {
        Self {
            snake: 0,
            prefix: "srs_".into(),
            config: None,
            log_format: LogFormat::Text,
            wait: WaitMode::Event,
            poll_interval_us: 200,
            clock: ClockMode::Monotonic,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LogFormat {
    Text,
    Json,
}

impl LogFormat {
    pub fn as_str(self) -> &'static str {
        match self {
            LogFormat::Text => "text",
            LogFormat::Json => "json",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum WaitMode {
    Poll,
    Event,
}

impl WaitMode {
    pub fn as_str(self) -> &'static str {
        match self {
            WaitMode::Poll => "poll",
            WaitMode::Event => "event",
        }
    }
}
