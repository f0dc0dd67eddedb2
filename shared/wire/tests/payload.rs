//! Robot-link payloads: round trips, size bounds, typed errors; the link budget.

use heapless::Vec as HVec;
use proptest::prelude::*;
use srs_wire::payload::{
    DUTY_SCALE, LINK_VERSION, MAX_MODULES, angle_to_mrad, command_max_len, duty_to_q,
    mrad_to_angle, peek_kind, phase_to_q16, q_to_duty, q16_to_phase, telemetry_max_len,
};
use srs_wire::xbee::{MAX_RF_PAYLOAD, UNKNOWN16};
use srs_wire::{
    CommandPayload, Decoder, Frame, LinkPayload, Mode, ModuleDuty, ModuleTelemetry, PayloadError,
    PayloadKind, TelemetryPayload, TransmitRequest, link_budget,
};

fn worst_command(n: usize) -> CommandPayload {
    CommandPayload {
        seq: u32::MAX,
        frequency: f32::MAX,
        phase_delay: -1.0,
        phi: 0.3,
        enable: true,
        modules: (0..n)
            .map(|_| ModuleDuty {
                pos: DUTY_SCALE,
                neg: DUTY_SCALE,
            })
            .collect(),
    }
}

fn worst_telemetry(n: usize) -> TelemetryPayload {
    TelemetryPayload {
        seq: u32::MAX,
        cmd_seq: u32::MAX,
        robot_time_ms: u32::MAX,
        gait_phase: u16::MAX,
        vented: true,
        modules: (0..n)
            .map(|_| ModuleTelemetry {
                angle_mrad: i16::MIN,
                raw: u16::MAX,
                duty_a: DUTY_SCALE,
                duty_b: DUTY_SCALE,
            })
            .collect(),
    }
}

#[test]
fn worst_case_sizes_fit_the_rf_payload_for_8_modules() {
    let mut buf = [0u8; 256];
    for n in 0..=MAX_MODULES {
        let c = worst_command(n).encode(&mut buf).unwrap();
        assert_eq!(c, command_max_len(n), "command, {n} modules");
        let t = worst_telemetry(n).encode(&mut buf).unwrap();
        assert_eq!(t, telemetry_max_len(n), "telemetry, {n} modules");
    }
    assert!(command_max_len(MAX_MODULES) <= MAX_RF_PAYLOAD);
    assert!(telemetry_max_len(MAX_MODULES) <= MAX_RF_PAYLOAD);
    assert_eq!(command_max_len(8), 53);
    assert_eq!(telemetry_max_len(8), 85);
    assert_eq!(telemetry_max_len(4), 53);
}

#[test]
fn four_module_telemetry_frame_on_the_wire() {
    let mut payload = [0u8; 100];
    let n = worst_telemetry(4).encode(&mut payload).unwrap();
    let frame = Frame::TransmitRequest(TransmitRequest {
        frame_id: 1,
        dest64: 0,
        dest16: UNKNOWN16,
        radius: 0,
        options: 0,
        data: &payload[..n],
    });
    assert_eq!(frame.encoded_len(Mode::Unescaped), 71);
    let mut wire = [0u8; 300];
    let len = frame.encode(Mode::Escaped, &mut wire).unwrap();
    assert!(len <= Frame::max_wire_len(14 + 53, Mode::Escaped));
    // And it comes back out through the decoder and the payload decoder.
    let mut dec = Decoder::new(Mode::Escaped);
    let f = dec.push_slice_first(&wire[..len]);
    assert_eq!(TelemetryPayload::decode(&f).unwrap(), worst_telemetry(4));
}

trait FirstRf {
    fn push_slice_first(&mut self, bytes: &[u8]) -> Vec<u8>;
}

impl FirstRf for Decoder {
    fn push_slice_first(&mut self, bytes: &[u8]) -> Vec<u8> {
        let mut out = None;
        self.push_slice(bytes, |f| {
            out.get_or_insert_with(|| f.rf_data().expect("data frame").to_vec());
        });
        out.expect("a frame")
    }
}

#[test]
fn typed_errors() {
    let mut buf = [0u8; 128];
    let n = worst_command(4).encode(&mut buf).unwrap();
    let good_v = buf[..n].to_vec();
    let good = &good_v[..];

    assert_eq!(CommandPayload::decode(&[]), Err(PayloadError::Empty));
    let mut v = good.to_vec();
    v[0] = 7;
    assert_eq!(
        CommandPayload::decode(&v),
        Err(PayloadError::WrongVersion { got: 7 })
    );
    assert!(
        PayloadError::WrongVersion { got: 7 }
            .to_string()
            .contains("version 7")
    );
    assert_eq!(
        CommandPayload::decode(&[LINK_VERSION]),
        Err(PayloadError::Truncated)
    );
    assert_eq!(
        CommandPayload::decode(&[LINK_VERSION, 9, 0]),
        Err(PayloadError::UnknownKind { got: 9 })
    );
    assert_eq!(
        TelemetryPayload::decode(good),
        Err(PayloadError::WrongKind {
            got: PayloadKind::Command,
            expected: PayloadKind::Telemetry
        })
    );
    for cut in 2..good.len() {
        assert_eq!(
            CommandPayload::decode(&good[..cut]),
            Err(PayloadError::Truncated),
            "cut {cut}"
        );
    }
    let mut v = good.to_vec();
    v.extend_from_slice(&[1, 2]);
    assert_eq!(
        CommandPayload::decode(&v),
        Err(PayloadError::TrailingBytes { count: 2 })
    );
    // Nine modules: one more than the Vec holds.
    let mut v = good.to_vec();
    let len_at = 2 + 5 + 12 + 1;
    v[len_at] = 9;
    v.extend_from_slice(&[0; 4 * 5]);
    assert_eq!(CommandPayload::decode(&v), Err(PayloadError::Malformed));
    // A bool that is neither 0 nor 1.
    let mut v = good.to_vec();
    v[len_at - 1] = 2;
    assert_eq!(CommandPayload::decode(&v), Err(PayloadError::Malformed));
    // Duty out of range, both ways.
    let mut c = worst_command(2);
    c.modules[1].neg = DUTY_SCALE + 1;
    assert_eq!(
        c.encode(&mut buf),
        Err(PayloadError::OutOfRange {
            field: "command.duty_neg"
        })
    );
    let mut v = good.to_vec();
    v[len_at + 1..len_at + 3].copy_from_slice(&(DUTY_SCALE + 1).to_le_bytes());
    assert_eq!(
        CommandPayload::decode(&v),
        Err(PayloadError::OutOfRange {
            field: "command.duty_pos"
        })
    );
    let mut c = worst_command(1);
    c.frequency = f32::NAN;
    assert_eq!(
        c.encode(&mut buf),
        Err(PayloadError::OutOfRange {
            field: "command.frequency"
        })
    );
    // Short output buffer.
    assert_eq!(
        worst_telemetry(8).encode(&mut buf[..40]),
        Err(PayloadError::BufferTooSmall { available: 40 })
    );
    assert_eq!(
        worst_telemetry(0).encode(&mut buf[..1]),
        Err(PayloadError::BufferTooSmall { available: 1 })
    );
    assert_eq!(peek_kind(good), Ok(PayloadKind::Command));
}

#[test]
fn quantisation() {
    assert_eq!(duty_to_q(0.0), 0);
    assert_eq!(duty_to_q(1.0), DUTY_SCALE);
    assert_eq!(duty_to_q(2.0), DUTY_SCALE);
    assert_eq!(duty_to_q(-1.0), 0);
    assert_eq!(duty_to_q(f32::NAN), 0);
    assert_eq!(duty_to_q(0.12345), 1235);
    assert!((q_to_duty(1235) - 0.1235).abs() < 1e-6);
    assert_eq!(q_to_duty(u16::MAX), 1.0);
    assert_eq!(angle_to_mrad(0.8105), 811);
    assert_eq!(angle_to_mrad(-0.8105), -811);
    assert_eq!(angle_to_mrad(100.0), i16::MAX);
    assert_eq!(angle_to_mrad(-100.0), i16::MIN);
    assert_eq!(angle_to_mrad(f32::NAN), 0);
    assert!((mrad_to_angle(-811) + 0.811).abs() < 1e-6);
    assert_eq!(phase_to_q16(0.0), 0);
    assert_eq!(phase_to_q16(core::f32::consts::PI), 32768);
    assert_eq!(phase_to_q16(-core::f32::consts::FRAC_PI_2), 49152);
    assert_eq!(
        phase_to_q16(5.0 * core::f32::consts::TAU + 0.5 * core::f32::consts::PI),
        16384
    );
    assert_eq!(phase_to_q16(f32::INFINITY), 0);
    assert!((q16_to_phase(32768) - core::f32::consts::PI).abs() < 1e-6);
}

#[test]
fn link_budget_numbers() {
    let slow = link_budget(9600, 60.0, 60.0, 4);
    let fast = link_budget(115_200, 60.0, 60.0, 4);
    assert_eq!(fast.telemetry_frame_bytes, 80);
    assert_eq!(fast.command_frame_bytes, 62);
    assert_eq!(fast.uplink_bps, 54_600);
    assert_eq!(fast.required_bps, 54_600);
    assert!(fast.fits && fast.utilisation < 0.5);
    assert!(!slow.fits && slow.utilisation > 5.0);
    assert_eq!(slow.available_bps, 9600);
    let ten = link_budget(9600, 10.0, 10.0, 4);
    assert!(ten.fits, "{ten:?}");
    // Eight modules at 60 Hz still fit 115200.
    assert!(link_budget(115_200, 60.0, 60.0, 8).fits);
    // Payloads over the RF limit never fit, whatever the baud.
    assert!(!link_budget(1_000_000, 1.0, 1.0, 12).fits);
    // Nonsense rates count as zero; zero baud never fits anything but silence.
    let z = link_budget(0, f32::NAN, -5.0, 4);
    assert_eq!(z.required_bps, 0);
    assert!(z.fits);
    assert!(!link_budget(0, 1.0, 0.0, 4).fits);
    let _ = link_budget(u32::MAX, f32::MAX, f32::MAX, usize::MAX);
}

fn command() -> impl Strategy<Value = CommandPayload> {
    let duty = (0..=DUTY_SCALE, 0..=DUTY_SCALE).prop_map(|(pos, neg)| ModuleDuty { pos, neg });
    (
        any::<u32>(),
        -1e6f32..1e6,
        -10f32..10.0,
        -1f32..1.0,
        any::<bool>(),
        prop::collection::vec(duty, 0..=MAX_MODULES),
    )
        .prop_map(
            |(seq, frequency, phase_delay, phi, enable, m)| CommandPayload {
                seq,
                frequency,
                phase_delay,
                phi,
                enable,
                modules: HVec::from_slice(&m).unwrap(),
            },
        )
}

fn telemetry() -> impl Strategy<Value = TelemetryPayload> {
    let module = (any::<i16>(), any::<u16>(), 0..=DUTY_SCALE, 0..=DUTY_SCALE).prop_map(
        |(angle_mrad, raw, duty_a, duty_b)| ModuleTelemetry {
            angle_mrad,
            raw,
            duty_a,
            duty_b,
        },
    );
    (
        any::<u32>(),
        any::<u32>(),
        any::<u32>(),
        any::<u16>(),
        any::<bool>(),
        prop::collection::vec(module, 0..=MAX_MODULES),
    )
        .prop_map(
            |(seq, cmd_seq, robot_time_ms, gait_phase, vented, m)| TelemetryPayload {
                seq,
                cmd_seq,
                robot_time_ms,
                gait_phase,
                vented,
                modules: HVec::from_slice(&m).unwrap(),
            },
        )
}

proptest! {
    #[test]
    fn command_round_trips(c in command()) {
        let mut buf = [0u8; MAX_RF_PAYLOAD];
        let n = c.encode(&mut buf).unwrap();
        prop_assert!(n <= command_max_len(c.n_modules()));
        prop_assert_eq!(CommandPayload::decode(&buf[..n]), Ok(c.clone()));
        prop_assert_eq!(LinkPayload::decode(&buf[..n]), Ok(LinkPayload::Command(c)));
    }

    #[test]
    fn telemetry_round_trips(t in telemetry()) {
        let mut buf = [0u8; MAX_RF_PAYLOAD];
        let n = LinkPayload::Telemetry(t.clone()).encode(&mut buf).unwrap();
        prop_assert!(n <= telemetry_max_len(t.n_modules()));
        prop_assert_eq!(TelemetryPayload::decode(&buf[..n]), Ok(t));
    }

    #[test]
    fn truncated_payloads_are_errors(t in telemetry(), cut in any::<prop::sample::Index>()) {
        let mut buf = [0u8; MAX_RF_PAYLOAD];
        let n = t.encode(&mut buf).unwrap();
        let cut = cut.index(n);
        prop_assert!(TelemetryPayload::decode(&buf[..cut]).is_err());
    }

    #[test]
    fn garbage_payloads_never_panic(mut bytes in prop::collection::vec(any::<u8>(), 0..120), kind in 1u8..=2) {
        let _ = LinkPayload::decode(&bytes);
        // With a valid header the body decoder itself gets the garbage.
        if bytes.len() >= 2 {
            bytes[0] = LINK_VERSION;
            bytes[1] = kind;
        }
        let _ = LinkPayload::decode(&bytes);
        let _ = CommandPayload::decode(&bytes);
        let _ = TelemetryPayload::decode(&bytes);
    }

    #[test]
    fn quantisation_round_trips(d in 0f32..=1.0, a in -30f32..30.0, p in 0f32..core::f32::consts::TAU) {
        prop_assert!((q_to_duty(duty_to_q(d)) - d).abs() <= 0.5 / f32::from(DUTY_SCALE) + 1e-6);
        prop_assert!((mrad_to_angle(angle_to_mrad(a)) - a).abs() <= 0.0005 + 1e-5);
        let back = q16_to_phase(phase_to_q16(p));
        let err = (back - p).abs();
        prop_assert!(err.min(core::f32::consts::TAU - err) <= 1e-4);
    }
}

#[test]
fn link_budget_table_in_the_docs() {
    let four = link_budget(115_200, 60.0, 60.0, 4);
    assert_eq!((four.uplink_bps, four.downlink_bps), (54_600, 43_800));
    let eight = link_budget(115_200, 60.0, 60.0, 8);
    assert_eq!(
        (eight.telemetry_frame_bytes, eight.command_frame_bytes),
        (116, 80)
    );
    assert_eq!((eight.uplink_bps, eight.downlink_bps), (76_200, 54_600));
    assert!((eight.utilisation - 0.661).abs() < 0.001);
    let ten = link_budget(9600, 10.0, 10.0, 4);
    assert!((ten.utilisation - 0.948).abs() < 0.001, "{ten:?}");
}
