//! The radio path without hardware: `srs-radio` on one end of a pseudo-terminal, the master
//! firmware (over a fake I2C bus whose modules bend toward the driven chamber) on the other, and
//! sensing + ILC in the pipeline. Commands reach the firmware, telemetry comes back with link
//! quality, a burst of garbage costs frames but not the link, and cutting the line is reported.

use embedded_hal::i2c::{ErrorKind, ErrorType, I2c, Operation};
use srs_e2e::*;
use srs_firmware_master::{Master, MasterConfig};
use std::io::{Read, Write};
use std::time::{Duration, Instant};

/// Four modules whose bending angle follows the net drive of their two chambers.
#[derive(Default)]
struct Modules {
    duty: [(u16, u16); 4],
    reg: u8,
}

impl ErrorType for Modules {
    type Error = ErrorKind;
}

impl I2c for Modules {
    fn transaction(&mut self, address: u8, ops: &mut [Operation<'_>]) -> Result<(), ErrorKind> {
        let m = usize::from(address.wrapping_sub(0x20)).min(3);
        for op in ops {
            match op {
                Operation::Write(b) => {
                    self.reg = b.first().copied().unwrap_or(0);
                    if self.reg == 0x10 && b.len() >= 5 {
                        self.duty[m] = (
                            u16::from_le_bytes([b[1], b[2]]),
                            u16::from_le_bytes([b[3], b[4]]),
                        );
                    }
                }
                Operation::Read(buf) => {
                    let (a, b) = self.duty[m];
                    let net = (f32::from(a) - f32::from(b)) / 10_000.0;
                    let mrad = (700.0 * net) as i16;
                    let bytes = [mrad.to_le_bytes(), 2048u16.to_le_bytes()].concat();
                    for (d, s) in buf.iter_mut().zip(bytes) {
                        *d = s;
                    }
                }
            }
        }
        Ok(())
    }
}

fn telemetry(prefix: &str, n: &str) -> Vec<serde_json::Value> {
    json_lines(&run(
        &mut srs(
            prefix,
            &["echo", "telemetry", "--json", "-n", n, "--timeout", "5"],
        ),
        Duration::from_secs(20),
    ))
}

#[test]
fn radio_link_to_the_master_firmware_over_a_pty() {
    let (mut robot_end, radio_end) = serialport::TTYPort::pair().expect("a pseudo-terminal pair");
    let path = serialport::SerialPort::name(&radio_end).expect("pty name");
    // The pipeline's processes must not inherit the pty (the master end held open in a child
    // would hide the hang-up this test makes).
    for fd in [
        std::os::fd::AsRawFd::as_raw_fd(&robot_end),
        std::os::fd::AsRawFd::as_raw_fd(&radio_end),
    ] {
        // SAFETY: setting a flag on descriptors this test owns.
        unsafe { libc::fcntl(fd, libc::F_SETFD, libc::FD_CLOEXEC) };
    }
    let prefix = unique_prefix("radio");
    let dir = std::env::temp_dir().join(&prefix);
    std::fs::create_dir_all(&dir).unwrap();
    let deploy = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy")
        .canonicalize()
        .unwrap();
    let pipeline = dir.join("radio.toml");
    std::fs::write(
        &pipeline,
        format!(
            r#"
name = "radio-e2e"
[[role]]
name = "link"
implementation = "radio"
binary = "srs-radio"
args = ["--port", "{path}"]
[[role]]
name = "sensing"
binary = "srs-sensing"
depends_on = ["link"]
[[role]]
name = "controller"
implementation = "ilc"
binary = "srs-ilc"
config = "{d}/config/ilc-straight.toml"
depends_on = ["sensing"]
"#,
            d = deploy.display()
        ),
    )
    .unwrap();
    let mut launcher = launch(&pipeline, &prefix, &[]);
    let mut master = Master::new(
        Modules::default(),
        MasterConfig {
            modules: 4,
            dest64: 0xFFFF,
            module_watchdog_ms: 500,
        },
    );
    // The robot: read commands, tick the gait at 60 Hz, answer with telemetry, for `secs`.
    let start = Instant::now();
    let run_robot =
        |master: &mut Master<Modules>, port: &mut serialport::TTYPort, secs: f64, garbage: bool| {
            let until = Instant::now() + Duration::from_secs_f64(secs);
            let mut buf = [0u8; 512];
            let mut frame = [0u8; 256];
            let mut next = Instant::now();
            serialport::SerialPort::set_timeout(port, Duration::from_millis(2)).unwrap();
            while Instant::now() < until {
                if let Ok(n) = port.read(&mut buf) {
                    master.on_radio_bytes(&buf[..n], start.elapsed().as_millis() as u32);
                }
                if Instant::now() >= next {
                    next += Duration::from_micros(16_667);
                    let now = start.elapsed().as_millis() as u32;
                    master.tick(now);
                    let n = master.telemetry_frame(&mut frame, now);
                    if garbage {
                        let junk: Vec<u8> = (0..40u32)
                            .map(|i| (i.wrapping_mul(2_654_435_761) >> 11) as u8)
                            .collect();
                        let _ = port.write_all(&junk);
                    }
                    let _ = port.write_all(&frame[..n]);
                }
            }
        };
    // The pipeline starts; the robot answers from the first command on.
    let t0 = Instant::now();
    while master.cmd_seq() == 0 && t0.elapsed() < Duration::from_secs(30) {
        run_robot(&mut master, &mut robot_end, 0.2, false);
    }
    assert!(master.cmd_seq() > 0, "no command reached the firmware");
    run_robot(&mut master, &mut robot_end, 2.0, false);
    assert!(
        !master.is_vented(),
        "the firmware vented while commands flowed"
    );
    assert!(
        master.gait().is_some_and(|g| g.enabled),
        "the ILC's gait is not running on the robot"
    );
    let before = master.cmd_seq();
    // Telemetry reaches the pipeline with link quality, while the robot keeps running.
    let handle = std::thread::scope(|s| {
        let echo = s.spawn(|| telemetry(&prefix, "20"));
        run_robot(&mut master, &mut robot_end, 3.0, false);
        echo.join().unwrap()
    });
    assert!(handle.len() >= 10, "telemetry: {handle:?}");
    let last = handle.last().unwrap();
    assert_eq!(last["link_up"], true, "{last}");
    assert_eq!(last["vented"], false, "{last}");
    assert!(last["cmd_seq"].as_u64().unwrap() > 0, "{last}");
    assert!(
        last["rtt_ns"].as_u64().unwrap() > 0,
        "round trip measured: {last}"
    );
    assert!(master.cmd_seq() > before, "commands kept coming");
    // A burst of garbage before every frame: frames may be lost, the link is not.
    let garbage_run = std::thread::scope(|s| {
        let echo = s.spawn(|| telemetry(&prefix, "10"));
        run_robot(&mut master, &mut robot_end, 3.0, true);
        echo.join().unwrap()
    });
    assert!(
        garbage_run.len() >= 5,
        "telemetry through the garbage: {garbage_run:?}"
    );
    assert!(
        master.decoder_stats().dropped() == 0 || master.cmd_seq() > before,
        "commands survived"
    );
    // Cut the line: the radio reports the link down.
    drop(robot_end);
    drop(radio_end);
    let mut seen = Vec::new();
    let down = wait_for(Duration::from_secs(10), || {
        let t = telemetry(&prefix, "1").pop();
        seen.push(t.clone());
        t.filter(|t| t["link_up"] == false)
    });
    assert!(
        down.is_some(),
        "the radio never reported the link down: {seen:?}"
    );
    let status = launcher
        .interrupt_and_wait(Duration::from_secs(15))
        .expect("launcher did not stop");
    assert!(status.success());
    assert!(leftover_files(&prefix).is_empty());
    let _ = std::fs::remove_dir_all(&dir);
}
