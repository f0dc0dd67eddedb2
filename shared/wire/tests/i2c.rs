//! The register map is consistent.

use srs_wire::i2c::{self, Access, REGISTERS};

#[test]
fn registers_are_sorted_and_do_not_overlap() {
    for w in REGISTERS.windows(2) {
        assert!(
            w[0].addr + w[0].len <= w[1].addr,
            "{} overlaps {}",
            w[0].name,
            w[1].name
        );
    }
    for r in REGISTERS {
        assert_eq!(i2c::register_at(r.addr), Some(r));
        assert!(
            r.len == 1 || r.addr % 2 == 0,
            "{} is a misaligned u16",
            r.name
        );
    }
    assert_eq!(
        i2c::register_at(0x11),
        None,
        "inside DUTY_A is not a register start"
    );
    assert_eq!(
        i2c::ANGLE.addr + 2,
        i2c::RAW.addr,
        "one read gets angle and raw"
    );
    assert_eq!(
        i2c::DUTY_A.addr + 2,
        i2c::DUTY_B.addr,
        "one write sets both duties"
    );
    assert_eq!(i2c::STATUS.access, Access::Read);
    assert_eq!(i2c::CAL_COMMIT.access, Access::Write);
}

#[test]
fn module_addresses() {
    assert_eq!(i2c::module_address(0), Some(0x20));
    assert_eq!(i2c::module_address(7), Some(0x27));
    assert_eq!(i2c::module_address(8), None);
    for i in 0..i2c::MAX_MODULES {
        let a = i2c::module_address(i).unwrap();
        assert!((0x08..0x78).contains(&a), "reserved address");
        assert_eq!(i2c::module_index(a), Some(i));
    }
    assert_eq!(i2c::module_index(0x1F), None);
    assert_eq!(i2c::module_index(0x28), None);
}

#[test]
fn calibration_formula() {
    // 1000 µrad per count: 100 counts above zero is 100 mrad.
    assert_eq!(i2c::calibrated_angle_mrad(2148, 2048, 1000, 1200), 100);
    assert_eq!(i2c::calibrated_angle_mrad(1948, 2048, 1000, 1200), -120);
    assert_eq!(i2c::calibrated_angle_mrad(2048, 2048, 1000, 1200), 0);
    assert_eq!(
        i2c::calibrated_angle_mrad(u16::MAX, 0, i16::MAX, 0),
        i16::MAX
    );
    assert_eq!(
        i2c::calibrated_angle_mrad(0, u16::MAX, 0, i16::MAX),
        i16::MIN
    );
}
