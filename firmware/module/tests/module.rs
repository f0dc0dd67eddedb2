//! Host tests of the module controller: register map, valve PWM, watchdog, calibration, ILC.

use core::convert::Infallible;

use embedded_hal::pwm::{ErrorType, SetDutyCycle};
use embedded_hal_mock::eh1::MockError;
use embedded_hal_mock::eh1::pwm::{Mock, Transaction as P};
use srs_control::hall::HallCalibration;
use srs_firmware_module::{Calibration, Module};
use srs_wire::i2c::{self as map, control, status};

const MAX: u16 = 1000;

fn cal() -> Calibration {
    Calibration::symmetric(HallCalibration::default())
}

/// Mocks for both channels: `max_duty_cycle` once, then the given duties.
fn pwm(a: &[u16], b: &[u16]) -> (Mock, Mock) {
    let mk = |d: &[u16]| {
        let mut t = vec![P::max_duty_cycle(MAX)];
        t.extend(d.iter().map(|&x| P::set_duty_cycle(x)));
        Mock::new(&t)
    };
    (mk(a), mk(b))
}

fn done(m: Module<Mock, Mock>) {
    let (mut a, mut b) = m.release();
    a.done();
    b.done();
}

fn enable(m: &mut Module<Mock, Mock>, now: u32) {
    m.i2c_write(map::CONTROL.addr, &[control::ENABLE, 250, 0], now);
}

fn duty(m: &mut Module<Mock, Mock>, a: u16, b: u16, now: u32) {
    let [al, ah] = a.to_le_bytes();
    let [bl, bh] = b.to_le_bytes();
    m.i2c_write(map::DUTY_A.addr, &[al, ah, bl, bh], now);
}

fn read_u16(m: &Module<Mock, Mock>, reg: u8) -> u16 {
    let mut b = [0; 2];
    m.i2c_read(reg, &mut b);
    u16::from_le_bytes(b)
}

#[test]
fn pwm_follows_register_writes() {
    // First poll applies both channels; later ones only what changed. 12000 clamps to 10000.
    let (a, b) = pwm(&[1000, 500, 1000], &[0, 500, 333]);
    let mut m = Module::new(a, b, cal());
    enable(&mut m, 0);
    duty(&mut m, 10_000, 0, 0);
    m.poll(0);
    assert!(!m.is_vented());
    duty(&mut m, 10_000, 0, 10);
    m.poll(10); // unchanged: no PWM call
    duty(&mut m, 5000, 5000, 20);
    m.poll(20);
    duty(&mut m, 12_000, 3333, 30);
    m.poll(30);
    assert_eq!(read_u16(&m, map::DUTY_A.addr), 10_000);
    assert_eq!(m.applied(), (Some(10_000), Some(3333)));
    done(m);
}

#[test]
fn disabled_or_vent_bit_holds_the_valves_closed() {
    let (a, b) = pwm(&[0, 1000, 0], &[0, 200, 0]);
    let mut m = Module::new(a, b, cal());
    // Power-on: CONTROL = 0, so duties are written but not applied.
    duty(&mut m, 10_000, 2000, 0);
    m.poll(0);
    assert!(m.is_vented());
    assert_ne!(m.registers().u8(map::STATUS) & status::VENTED, 0);
    enable(&mut m, 5);
    m.poll(5);
    assert_eq!(m.registers().u8(map::STATUS) & status::VENTED, 0);
    m.i2c_write(map::CONTROL.addr, &[control::ENABLE | control::VENT], 6);
    m.poll(6);
    assert!(m.is_vented());
    done(m);
}

#[test]
fn watchdog_vents_after_watchdog_ms_and_rearms() {
    let (a, b) = pwm(&[1000, 0, 800], &[0, 200]);
    let mut m = Module::new(a, b, cal());
    enable(&mut m, 0);
    duty(&mut m, 10_000, 0, 0);
    for t in [0, 100, 200, 249] {
        m.poll(t);
        assert!(!m.is_vented(), "t={t}");
    }
    m.poll(250);
    assert!(m.is_vented());
    let s = m.registers().u8(map::STATUS);
    assert_ne!(s & status::WATCHDOG_TRIPPED, 0);
    assert_ne!(s & status::VENTED, 0);
    assert_eq!(
        read_u16(&m, map::DUTY_A.addr),
        0,
        "vented duties read back 0"
    );
    m.poll(400);
    assert_eq!(m.stats().watchdog_trips, 1);
    // A fresh duty write re-arms; the trip stays latched until CLEAR_FAULTS.
    duty(&mut m, 8000, 2000, 500);
    m.poll(500);
    assert!(!m.is_vented());
    assert_ne!(m.registers().u8(map::STATUS) & status::WATCHDOG_TRIPPED, 0);
    m.i2c_write(
        map::CONTROL.addr,
        &[control::ENABLE | control::CLEAR_FAULTS],
        510,
    );
    m.poll(510);
    assert_eq!(m.registers().u8(map::STATUS) & status::WATCHDOG_TRIPPED, 0);
    assert_eq!(
        m.registers().u8(map::CONTROL),
        control::ENABLE,
        "self-clearing"
    );
    done(m);
}

#[test]
fn watchdog_off_when_zero_and_fed_through_the_raw_register_file() {
    let (a, b) = pwm(&[1000], &[0]);
    let mut m = Module::new(a, b, cal());
    // A shim writing the register file directly: the write is seen at the next poll.
    m.registers_mut()
        .write(map::CONTROL.addr, &[control::ENABLE, 0, 0]);
    m.registers_mut().write(map::DUTY_A.addr, &[0x10, 0x27]);
    m.poll(0);
    m.poll(60_000);
    assert!(!m.is_vented());
    done(m);
}

#[test]
fn register_map_semantics() {
    // The final poll vents: the wrapped write below set CONTROL.VENT.
    let (a, b) = pwm(&[0], &[0]);
    let mut m = Module::new(a, b, cal());
    let mut id = [0; 2];
    m.i2c_read(map::WHO_AM_I.addr, &mut id);
    assert_eq!(id, [map::WHO_AM_I_VALUE, map::MAP_VERSION_VALUE]);
    assert_eq!(read_u16(&m, map::WATCHDOG_MS.addr), 250);
    // Read-only and unmapped bytes ignore writes; unmapped and write-only read 0.
    m.i2c_write(map::WHO_AM_I.addr, &[0xAA], 0);
    m.i2c_write(0x0A, &[0xAA], 0);
    m.i2c_write(map::ANGLE.addr, &[1, 2, 3, 4], 0);
    let mut b = [9; 4];
    m.i2c_read(map::WHO_AM_I.addr, &mut b[..1]);
    assert_eq!(b[0], map::WHO_AM_I_VALUE);
    m.i2c_read(0x0A, &mut b);
    assert_eq!(b, [0; 4]);
    m.i2c_read(map::ANGLE.addr, &mut b);
    assert_eq!(b, [0; 4]);
    m.i2c_write(map::CAL_COMMIT.addr, &[0x01], 0);
    m.i2c_read(map::CAL_COMMIT.addr, &mut b[..1]);
    assert_eq!(b[0], 0);
    // Reads past the end of the address space wrap without panicking.
    let mut big = [0; 300];
    m.i2c_read(0xF0, &mut big);
    m.i2c_write(0xFF, &[0xFF; 300], 0);
    assert_eq!(
        read_u16(&m, map::WATCHDOG_MS.addr),
        0xFFFF,
        "wrapped write reached it"
    );
    m.poll(0);
    done(m);
}

#[test]
fn hall_reading_to_angle_through_the_calibration() {
    let (a, b) = pwm(&[0], &[0]);
    let hall = HallCalibration::default();
    let mut m = Module::new(a, b, cal());
    let raw = hall.quantise(hall.counts_from_angle(0.5));
    m.sample(raw, 0);
    let mut rx = [0; 6];
    // One auto-incremented read: ANGLE, RAW, SAMPLE_COUNT.
    m.i2c_read(map::ANGLE.addr, &mut rx);
    let angle = i16::from_le_bytes([rx[0], rx[1]]);
    assert!((angle - 500).abs() <= 2, "{angle}");
    assert_eq!(u16::from_le_bytes([rx[2], rx[3]]), raw);
    assert_eq!(u16::from_le_bytes([rx[4], rx[5]]), 1);
    let s = m.registers().u8(map::STATUS);
    assert_ne!(s & status::CAL_VALID, 0);
    assert_eq!(s & status::SENSOR_FAULT, 0);
    // Negative bend uses the other side's curve.
    m.sample(hall.quantise(hall.counts_from_angle(-0.3)), 1);
    assert!((read_u16(&m, map::ANGLE.addr) as i16 + 300).abs() <= 2);
    // A disconnected sensor reads 0: fault.
    m.sample(0, 2);
    assert_ne!(m.registers().u8(map::STATUS) & status::SENSOR_FAULT, 0);
    done(m);
}

#[test]
fn calibration_registers_and_commit() {
    let (a, b) = pwm(&[0], &[0]);
    let hall = HallCalibration::default();
    let mut m = Module::new(a, b, cal());
    // Slope at zero of the default curve: 1.2 rad / 1800 counts = 667 µrad per count.
    assert_eq!(read_u16(&m, map::CAL_ZERO.addr), 2048);
    assert_eq!(read_u16(&m, map::CAL_GAIN_POS.addr), 667);
    let raw = hall.quantise(hall.counts_from_angle(0.2));
    m.sample(raw, 0);
    let before = read_u16(&m, map::ANGLE.addr) as i16;
    // Double the positive-side gain: a small bend now reads about twice the angle.
    m.i2c_write(map::CAL_GAIN_POS.addr, &1334u16.to_le_bytes(), 1);
    m.poll(1);
    let after = read_u16(&m, map::ANGLE.addr) as i16;
    assert!(
        (f32::from(after) / f32::from(before) - 2.0).abs() < 0.05,
        "{before} {after}"
    );
    assert!(m.take_calibration_commit().is_none());
    m.i2c_write(map::CAL_COMMIT.addr, &[map::CAL_COMMIT_KEY], 2);
    let c = m.take_calibration_commit().expect("commit requested");
    assert!((c.pos.scale_rad - 1334e-6 * 1800.0).abs() < 1e-9);
    assert!(m.take_calibration_commit().is_none(), "once");
    // An invalid gain: CAL_VALID clear and ANGLE reads 0.
    m.i2c_write(map::CAL_GAIN_NEG.addr, &0u16.to_le_bytes(), 3);
    m.poll(3);
    assert_eq!(m.registers().u8(map::STATUS) & status::CAL_VALID, 0);
    assert_eq!(read_u16(&m, map::ANGLE.addr), 0);
    done(m);
}

#[test]
fn pwm_error_is_counted_and_retried() {
    let a = Mock::new(&[
        P::max_duty_cycle(MAX),
        P::set_duty_cycle(1000).with_error(MockError::Io(std::io::ErrorKind::Other)),
        P::set_duty_cycle(1000),
    ]);
    let b = Mock::new(&[P::max_duty_cycle(MAX), P::set_duty_cycle(0)]);
    let mut m = Module::new(a, b, cal());
    enable(&mut m, 0);
    duty(&mut m, 10_000, 0, 0);
    m.poll(0);
    assert_eq!(m.stats().pwm_errors, 1);
    assert_eq!(m.applied(), (None, Some(0)));
    m.poll(10);
    assert_eq!(m.applied(), (Some(10_000), Some(0)));
    done(m);
}

/// A PWM channel that records its duty (the ILC test needs a plant, not exact calls).
#[derive(Default)]
struct Rec(u16);
impl ErrorType for Rec {
    type Error = Infallible;
}
impl SetDutyCycle for Rec {
    fn max_duty_cycle(&self) -> u16 {
        10_000
    }
    fn set_duty_cycle(&mut self, duty: u16) -> Result<(), Infallible> {
        self.0 = duty;
        Ok(())
    }
}

#[test]
fn local_ilc_converges_to_the_desired_amplitudes() {
    let hall = HallCalibration::default();
    let mut m = Module::new(Rec::default(), Rec::default(), cal());
    m.set_ilc_open_loop_periods(0.0);
    let w = |m: &mut Module<Rec, Rec>, reg: u8, v: &[u8], t| m.i2c_write(reg, v, t);
    w(&mut m, map::CONTROL.addr, &[control::ENABLE], 0);
    w(&mut m, map::ILC_GAIN.addr, &5000u16.to_le_bytes(), 0);
    w(&mut m, map::ILC_DESIRED_POS.addr, &500i16.to_le_bytes(), 0);
    w(&mut m, map::ILC_DESIRED_NEG.addr, &400i16.to_le_bytes(), 0);
    w(&mut m, map::ILC_ENABLE.addr, &[1], 0);
    m.poll(0);
    assert_ne!(m.registers().u8(map::STATUS) & status::ILC_ACTIVE, 0);

    // Plant: a quasi-static bend of 0.8 rad per unit of the driving chamber's duty.
    let mut angle = 0.0f64;
    let period_ms = 1000u32;
    for t in (0..40 * period_ms).step_by(10) {
        let positive = t % period_ms < period_ms / 2;
        // The master's bang-bang gait.
        if positive {
            duty_rec(&mut m, 10_000, 0, t);
        } else {
            duty_rec(&mut m, 0, 10_000, t);
        }
        m.sample(hall.quantise(hall.counts_from_angle(angle)), t);
        let (a, b) = applied(&m);
        let target = if positive {
            0.8 * f64::from(a) / 1e4
        } else {
            -0.8 * f64::from(b) / 1e4
        };
        angle += (target - angle) * 0.2;
    }
    let (up, un) = m.ilc_duties().expect("ILC active");
    // Desired / gain: 0.5 / 0.8 and 0.4 / 0.8.
    assert!((up - 0.625).abs() < 0.01, "u+ = {up}");
    assert!((un - 0.5).abs() < 0.01, "u- = {un}");
    assert!(m.stats().ilc_periods >= 35);

    // ILC off: the master's duties pass through again.
    w(&mut m, map::ILC_ENABLE.addr, &[0], 40_000);
    duty_rec(&mut m, 10_000, 0, 40_000);
    m.poll(40_000);
    assert_eq!(applied(&m), (10_000, 0));
    assert_eq!(m.registers().u8(map::STATUS) & status::ILC_ACTIVE, 0);
}

fn duty_rec(m: &mut Module<Rec, Rec>, a: u16, b: u16, now: u32) {
    let [al, ah] = a.to_le_bytes();
    let [bl, bh] = b.to_le_bytes();
    m.i2c_write(map::DUTY_A.addr, &[al, ah, bl, bh], now);
}

fn applied(m: &Module<Rec, Rec>) -> (u16, u16) {
    let (a, b) = m.applied();
    (a.unwrap_or(0), b.unwrap_or(0))
}
