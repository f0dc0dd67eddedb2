//! Host tests of the master: exact I2C traffic, dead man, radio robustness, telemetry.

use core::f32::consts::FRAC_PI_2;

use embedded_hal::i2c::ErrorKind;
use embedded_hal_mock::eh1::i2c::{Mock, Transaction as T};
use srs_firmware_master::{DEAD_MAN_MS, Master, MasterConfig, TELEMETRY_FRAME_MAX};
use srs_wire::heapless::Vec as HVec;
use srs_wire::{
    CommandPayload, Decoder, Frame, Mode, ModuleDuty, ReceivePacket, Rx16, TelemetryPayload,
};

const BASE64: u64 = 0x0013_A200_4105_2B3C;
const FULL: u16 = 10_000;
/// Init write: CONTROL = ENABLE | CLEAR_FAULTS, WATCHDOG_MS = 250.
const INIT: [u8; 4] = [0x03, 0x81, 0xFA, 0x00];

fn cfg() -> MasterConfig {
    MasterConfig {
        modules: 4,
        dest64: BASE64,
        module_watchdog_ms: 250,
    }
}

fn command(seq: u32, modules: usize) -> CommandPayload {
    let mut m = HVec::new();
    for _ in 0..modules {
        m.push(ModuleDuty {
            pos: FULL,
            neg: FULL,
        })
        .unwrap();
    }
    CommandPayload {
        seq,
        frequency: 1.0,
        phase_delay: FRAC_PI_2,
        phi: 0.0,
        enable: true,
        modules: m,
    }
}

/// RF data inside a 0x90 Receive Packet, API mode 2.
fn rx_frame(rf: &[u8]) -> Vec<u8> {
    let f = Frame::ReceivePacket(ReceivePacket {
        src64: BASE64,
        src16: 0xFFFE,
        options: 0x01,
        data: rf,
    });
    let mut out = vec![0; 256];
    let n = f.encode(Mode::Escaped, &mut out).unwrap();
    out.truncate(n);
    out
}

fn cmd_frame(c: &CommandPayload) -> Vec<u8> {
    let mut rf = [0u8; 100];
    let n = c.encode(&mut rf).unwrap();
    rx_frame(&rf[..n])
}

fn le(v: u16) -> [u8; 2] {
    v.to_le_bytes()
}

/// The transactions of one tick for module `i` with duties (a, b) and read-back (angle, raw).
fn module_txns(i: u8, init: bool, (a, b): (u16, u16), (angle, raw): (i16, u16)) -> Vec<T> {
    let addr = 0x20 + i;
    let mut v = Vec::new();
    if init {
        v.push(T::write(addr, INIT.to_vec()));
    }
    let [al, ah] = le(a);
    let [bl, bh] = le(b);
    v.push(T::write(addr, vec![0x10, al, ah, bl, bh]));
    let [xl, xh] = angle.to_le_bytes();
    let [rl, rh] = le(raw);
    v.push(T::write_read(addr, vec![0x14], vec![xl, xh, rl, rh]));
    v
}

fn tick_txns(init: bool, duties: &[(u16, u16)]) -> Vec<T> {
    duties
        .iter()
        .enumerate()
        .flat_map(|(i, &d)| module_txns(i as u8, init, d, (0, 2048)))
        .collect()
}

/// Bang-bang, f = 1 Hz, Δβ = π/2, for 0 < t < 0.25 s: ψ_i = 2πt − iπ/2 puts modules 0..4 in
/// halves +, −, −, + (module 3: sin(2πt − 3π/2) = cos 2πt > 0). Positive: A = u⁺ = 1, B = 0;
/// negative: B = u⁻ = 1, A = 0.
const PNNP: [(u16, u16); 4] = [(FULL, 0), (0, FULL), (0, FULL), (FULL, 0)];
const VENT: [(u16, u16); 4] = [(0, 0); 4];

#[test]
fn tick_transactions_exact() {
    let mut expect = Vec::new();
    // t = 100 ms: first tick configures each module, then duties, then reads ANGLE + RAW.
    for (i, (d, rb)) in PNNP
        .iter()
        .zip([(123i16, 2100u16), (-45, 1990), (0, 2048), (700, 2900)])
        .enumerate()
    {
        expect.extend(module_txns(i as u8, true, *d, rb));
    }
    // t = 116 ms: same halves, no re-configuration.
    expect.extend(tick_txns(false, &PNNP));
    let mut m = Master::new(Mock::new(&expect), cfg());
    m.on_radio_bytes(&cmd_frame(&command(1, 4)), 0);
    m.tick(100);
    let t = m.telemetry(100);
    let angles: Vec<i16> = t.modules.iter().map(|x| x.angle_mrad).collect();
    let raws: Vec<u16> = t.modules.iter().map(|x| x.raw).collect();
    assert_eq!(angles, [123, -45, 0, 700]);
    assert_eq!(raws, [2100, 1990, 2048, 2900]);
    assert_eq!((t.modules[1].duty_a, t.modules[1].duty_b), (0, FULL));
    m.tick(116);
    assert_eq!(m.stats().i2c_errors, 0);
    m.release().done();
}

#[test]
fn partial_duties_follow_eq1() {
    // u⁺ = 0.8 on module 0 → A = 8000, B = 2000; u⁻ = 0.6 on module 1 → A = 4000, B = 6000.
    let mut c = command(1, 4);
    c.modules[0].pos = 8000;
    c.modules[1].neg = 6000;
    let duties = [(8000, 2000), (4000, 6000), (0, FULL), (FULL, 0)];
    let mut m = Master::new(Mock::new(&tick_txns(true, &duties)), cfg());
    m.on_radio_bytes(&cmd_frame(&c), 0);
    m.tick(100);
    m.release().done();
}

#[test]
fn i2c_errors_counted_and_module_reconfigured() {
    let mut expect = Vec::new();
    expect.extend(module_txns(0, true, PNNP[0], (0, 2048)));
    // Module 1 NACKs its duty write: the rest of its tick is skipped, 2 and 3 are served.
    expect.push(T::write(0x21, INIT.to_vec()));
    expect.push(
        T::write(0x21, vec![0x10, 0, 0, 0x10, 0x27]).with_error(ErrorKind::NoAcknowledge(
            embedded_hal::i2c::NoAcknowledgeSource::Address,
        )),
    );
    expect.extend(module_txns(2, true, PNNP[2], (0, 2048)));
    // Module 3's read fails.
    expect.push(T::write(0x23, INIT.to_vec()));
    expect.push(T::write(0x23, vec![0x10, 0x10, 0x27, 0, 0]));
    expect.push(T::write_read(0x23, vec![0x14], vec![0; 4]).with_error(ErrorKind::Bus));
    // Next tick: 1 and 3 are configured again.
    expect.extend(module_txns(0, false, PNNP[0], (0, 2048)));
    expect.extend(module_txns(1, true, PNNP[1], (0, 2048)));
    expect.extend(module_txns(2, false, PNNP[2], (0, 2048)));
    expect.extend(module_txns(3, true, PNNP[3], (0, 2048)));
    let mut m = Master::new(Mock::new(&expect), cfg());
    m.on_radio_bytes(&cmd_frame(&command(1, 4)), 0);
    m.tick(100);
    assert_eq!(m.stats().i2c_errors, 2);
    m.tick(116);
    assert_eq!(m.stats().i2c_errors, 2);
    m.release().done();
}

#[test]
fn vented_before_any_command() {
    let mut m = Master::new(Mock::new(&tick_txns(true, &VENT)), cfg());
    m.tick(0);
    assert!(m.is_vented());
    let t = m.telemetry(0);
    assert!(t.vented);
    m.release().done();
}

#[test]
fn dead_man_timing_and_rearm() {
    let mut expect = Vec::new();
    expect.extend(tick_txns(true, &PNNP)); // 100
    expect.extend(tick_txns(false, &PNNP)); // 200
    expect.extend(tick_txns(false, &PNNP)); // 249
    expect.extend(tick_txns(false, &VENT)); // 251
    expect.extend(tick_txns(false, &VENT)); // 290
    // Re-armed at 300: the gait restarts from t = 0, so at 316 ms the halves are +, −, −, +.
    expect.extend(tick_txns(false, &PNNP)); // 316
    let mut m = Master::new(Mock::new(&expect), cfg());
    m.on_radio_bytes(&cmd_frame(&command(7, 4)), 0);
    for t in [100, 200, 249] {
        m.tick(t);
        assert!(!m.is_vented(), "t={t}");
        assert!(!m.telemetry(t).vented);
    }
    m.tick(251);
    assert!(m.is_vented());
    let t = m.telemetry(251);
    assert!(t.vented);
    assert!(t.modules.iter().all(|x| x.duty_a == 0 && x.duty_b == 0));
    assert_eq!(t.cmd_seq, 7);
    m.tick(290);
    assert_eq!(m.stats().dead_man_trips, 1);
    // After the dead man a restarted base station's seq 0 is accepted.
    m.on_radio_bytes(&cmd_frame(&command(0, 4)), 300);
    assert!(!m.is_vented());
    m.tick(316);
    assert!(!m.telemetry(316).vented);
    assert_eq!(m.cmd_seq(), 0);
    m.release().done();
}

#[test]
fn commands_keep_the_dead_man_armed() {
    // A command every 200 ms: never 250 ms without one, so the gait runs on from t = 0.
    let mut expect = tick_txns(true, &PNNP);
    for _ in 0..5 {
        expect.extend(tick_txns(false, &PNNP));
    }
    let mut m = Master::new(Mock::new(&expect), cfg());
    let mut seq = 0;
    for k in 0..6u32 {
        for dt in [0, 200, 400, 600, 800, 1000] {
            seq += 1;
            m.on_radio_bytes(&cmd_frame(&command(seq, 4)), k * 1000 + dt);
        }
        // Ticks at 0.1 s past whole periods: the halves are +, −, −, + again.
        m.tick(k * 1000 + 1100);
        assert!(!m.is_vented());
    }
    assert_eq!(m.stats().dead_man_trips, 0);
    assert_eq!(m.stats().commands_applied, 36);
    m.release().done();
}

#[test]
fn malformed_radio_input_is_counted_and_harmless() {
    // One tick at 100 with the good command's gait, then the dead man at 260: nothing that
    // arrived at 200 counted as a valid command.
    let mut expect = tick_txns(true, &PNNP);
    expect.extend(tick_txns(false, &VENT));
    let mut m = Master::new(Mock::new(&expect), cfg());
    let good = command(5, 4);
    m.on_radio_bytes(&cmd_frame(&good), 0);
    let gait = *m.gait().unwrap();
    m.tick(100);

    let mut junk = Vec::new();
    junk.extend_from_slice(&[0x00, 0xFF, 0x13, 0x55]); // line noise
    let mut bad_sum = cmd_frame(&command(6, 4));
    let last = bad_sum.len() - 1;
    bad_sum[last] ^= 0x01; // checksum byte
    junk.extend(bad_sum);
    let mut rf = [0u8; 100];
    let n = command(7, 4).encode(&mut rf).unwrap();
    let mut wrong_version = rf[..n].to_vec();
    wrong_version[0] = 9;
    junk.extend(rx_frame(&wrong_version));
    let mut nan = rf[..n].to_vec();
    nan[3..7].copy_from_slice(&f32::NAN.to_le_bytes()); // [ver, kind, seq=7, freq…]
    junk.extend(rx_frame(&nan));
    junk.extend(rx_frame(&rf[..n - 3])); // truncated payload
    junk.extend(cmd_frame(&command(8, 3))); // wrong module count
    let mut phi = command(9, 4);
    phi.phi = 1.5; // a valid payload, but a gait Eq. 1 refuses
    junk.extend(cmd_frame(&phi));
    junk.extend(cmd_frame(&command(5, 4))); // duplicate: stale
    junk.extend(cmd_frame(&command(4, 4))); // reordered: stale
    junk.extend_from_slice(&[0x7E, 0x00, 0x10, 0x90]); // cut off by the next frame
    junk.extend(rx_frame(&[])); // 0x90 without RF data
    m.on_radio_bytes(&junk, 200);

    let s = *m.stats();
    assert_eq!(s.commands_applied, 1);
    assert_eq!(s.commands_malformed, 6, "{s:?}");
    assert_eq!(s.commands_stale, 2);
    let d = *m.decoder_stats();
    assert_eq!(d.bad_checksum, 1);
    assert_eq!(d.truncated, 1);
    assert!(d.garbage_bytes >= 4);
    assert_eq!(m.gait(), Some(&gait));
    assert_eq!(m.cmd_seq(), 5);
    m.tick(260);
    assert!(m.is_vented());
    m.release().done();
}

#[test]
fn random_bytes_never_panic() {
    let mut m = Master::new(Mock::new(&[]), cfg());
    let mut x: u32 = 0x1234_5678;
    let mut buf = [0u8; 64];
    for k in 0..2000 {
        for b in buf.iter_mut() {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            *b = if x.is_multiple_of(7) { 0x7E } else { x as u8 };
        }
        m.on_radio_bytes(&buf, k);
    }
    assert_eq!(m.stats().commands_applied, 0);
    assert!(m.gait().is_none());
    m.release().done();
}

#[test]
fn rx16_frames_carry_commands_too() {
    let mut m = Master::new(Mock::new(&tick_txns(true, &PNNP)), cfg());
    let mut rf = [0u8; 100];
    let n = command(1, 4).encode(&mut rf).unwrap();
    let f = Frame::Rx16(Rx16 {
        src16: 0x0001,
        rssi: 0x28,
        options: 0,
        data: &rf[..n],
    });
    let mut wire = [0u8; 256];
    let len = f.encode(Mode::Escaped, &mut wire).unwrap();
    // Split across two UART reads.
    m.on_radio_bytes(&wire[..5], 0);
    m.on_radio_bytes(&wire[5..len], 0);
    assert_eq!(m.stats().commands_applied, 1);
    m.tick(100);
    m.release().done();
}

#[test]
fn telemetry_frame_decodes_back() {
    let mut expect = Vec::new();
    for (i, d) in PNNP.iter().enumerate() {
        expect.extend(module_txns(
            i as u8,
            true,
            *d,
            (100 * i as i16 - 150, 2000 + i as u16),
        ));
    }
    expect.extend(tick_txns(false, &VENT));
    let mut m = Master::new(Mock::new(&expect), cfg());
    m.on_radio_bytes(&cmd_frame(&command(42, 4)), 0);
    m.tick(100);

    let decode = |wire: &[u8]| -> TelemetryPayload {
        let mut dec = Decoder::new(Mode::Escaped);
        let mut input = wire;
        let frame = dec.feed(&mut input).expect("one frame");
        assert!(input.is_empty());
        let Frame::TransmitRequest(tx) = frame else {
            panic!("not a 0x10: {frame:?}");
        };
        assert_eq!(tx.dest64, BASE64);
        assert_eq!(tx.dest16, 0xFFFE);
        assert_eq!(tx.frame_id, 0);
        TelemetryPayload::decode(tx.data).unwrap()
    };

    let mut buf = [0u8; TELEMETRY_FRAME_MAX];
    let n = m.telemetry_frame(&mut buf, 100);
    assert!(n > 0);
    let t = decode(&buf[..n]);
    assert_eq!(t.seq, 0);
    assert_eq!(t.cmd_seq, 42);
    assert_eq!(t.robot_time_ms, 100);
    assert!(!t.vented);
    // 0.1 cycles into the gait: phase 0.1 turn.
    assert!(
        (i32::from(t.gait_phase) - 6554).abs() <= 1,
        "{}",
        t.gait_phase
    );
    assert_eq!(t.modules.len(), 4);
    for (i, x) in t.modules.iter().enumerate() {
        assert_eq!(x.angle_mrad, 100 * i as i16 - 150);
        assert_eq!(x.raw, 2000 + i as u16);
        assert_eq!((x.duty_a, x.duty_b), PNNP[i]);
    }

    m.tick(400);
    let n = m.telemetry_frame(&mut buf, 400);
    let t = decode(&buf[..n]);
    assert_eq!(t.seq, 1);
    assert!(t.vented);
    assert!(t.modules.iter().all(|x| x.duty_a == 0 && x.duty_b == 0));

    // Too small a buffer: 0 bytes, counted, no panic.
    assert_eq!(m.telemetry_frame(&mut buf[..10], 400), 0);
    assert_eq!(m.stats().telemetry_errors, 1);
    m.release().done();
}

#[test]
fn dead_man_boundary_across_clock_wrap() {
    // The ms clock wraps after 49.7 days; elapsed time is computed wrapping. A disabled gait
    // writes 0/0 like the dead man, so the traffic is fixed and only `vented` differs.
    let t0 = u32::MAX - 100;
    let mut expect = module_txns(0, true, (0, 0), (0, 2048));
    expect.extend(module_txns(0, false, (0, 0), (0, 2048)));
    let mut m = Master::new(
        Mock::new(&expect),
        MasterConfig {
            modules: 1,
            ..cfg()
        },
    );
    let mut c = command(1, 1);
    c.enable = false;
    m.on_radio_bytes(&cmd_frame(&c), t0);
    m.tick(t0.wrapping_add(DEAD_MAN_MS - 1));
    assert!(!m.is_vented());
    m.tick(t0.wrapping_add(DEAD_MAN_MS));
    assert!(m.is_vented(), "exactly 250 ms without a command vents");
    m.release().done();
}
