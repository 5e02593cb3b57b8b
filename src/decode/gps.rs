//! `GPS_RAW_INT` / `GPS2_RAW` → [`GpsSample`]. Units at the edge: lat/lon
//! degE7 → deg, alt mm (MSL) → m, `vel` cm/s + `cog` cdeg → north/east m/s
//! (there is no vertical velocity in these messages), `h_acc`/`v_acc` mm and
//! `vel_acc` mm/s → m, m/s with 0 = unknown. `eph`/`epv` are HDOP/VDOP × 100,
//! **not** metres, so they are not used as accuracies. `time_usec` is mapped
//! by the caller (boot or UNIX, see `clock`).

use super::check::{Rejected, check_range};
use crate::sample::GpsSample;

/// The fields of either GPS message, unpacked to one shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RawGps {
    pub lat_e7: i32,
    pub lon_e7: i32,
    pub alt_mm: i32,
    /// Ground speed, cm/s; `u16::MAX` = unknown.
    pub vel_cms: u16,
    /// Course over ground, cdeg 0..35999; `u16::MAX` = unknown.
    pub cog_cdeg: u16,
    pub fix_type: u8,
    /// 255 = unknown.
    pub satellites: u8,
    pub h_acc_mm: u32,
    pub v_acc_mm: u32,
    pub vel_acc_mmps: u32,
}

/// A GPS fix in SI units at boot time `time_us`.
pub fn to_sample(g: &RawGps, time_us: u64) -> Result<GpsSample, Rejected> {
    let lat_deg = g.lat_e7 as f64 / 1e7;
    let lon_deg = g.lon_e7 as f64 / 1e7;
    let alt_msl_m = g.alt_mm as f64 / 1000.0;
    check_range("lat", lat_deg, -90.0, 90.0)?;
    check_range("lon", lon_deg, -180.0, 180.0)?;
    // Dead Sea shore to well above any multicopter ceiling.
    check_range("alt", alt_msl_m, -1000.0, 100_000.0)?;
    let vel_valid = g.vel_cms != u16::MAX && g.cog_cdeg != u16::MAX;
    if g.cog_cdeg != u16::MAX {
        check_range("cog", g.cog_cdeg as f64, 0.0, 36_000.0)?;
    }
    let (vel_n_mps, vel_e_mps) = if vel_valid {
        let speed = g.vel_cms as f64 / 100.0;
        let course = (g.cog_cdeg as f64 / 100.0).to_radians();
        (speed * course.cos(), speed * course.sin())
    } else {
        (0.0, 0.0)
    };
    let mm = |v: u32| (v != 0).then_some(v as f64 / 1000.0);
    Ok(GpsSample {
        time_us,
        lat_deg,
        lon_deg,
        alt_msl_m,
        vel_n_mps,
        vel_e_mps,
        vel_valid,
        h_acc_m: mm(g.h_acc_mm),
        v_acc_m: mm(g.v_acc_mm),
        vel_acc_mps: mm(g.vel_acc_mmps),
        fix_type: g.fix_type,
        satellites: (g.satellites != u8::MAX).then_some(g.satellites),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn raw() -> RawGps {
        RawGps {
            lat_e7: 473_977_420,
            lon_e7: 85_455_940,
            alt_mm: 488_120,
            vel_cms: 500,
            cog_cdeg: 9000,
            fix_type: 3,
            satellites: 12,
            h_acc_mm: 800,
            v_acc_mm: 1500,
            vel_acc_mmps: 250,
        }
    }

    #[test]
    fn course_east_gives_east_velocity() {
        let s = to_sample(&raw(), 42).unwrap();
        assert!(s.vel_n_mps.abs() < 1e-12);
        assert_eq!(s.vel_e_mps, 5.0);
        assert_eq!(
            (s.lat_deg, s.lon_deg, s.alt_msl_m),
            (47.397742, 8.545594, 488.12)
        );
        assert_eq!(
            (s.h_acc_m, s.v_acc_m, s.vel_acc_mps),
            (Some(0.8), Some(1.5), Some(0.25))
        );
    }

    #[test]
    fn unknowns_are_none() {
        let mut g = raw();
        g.h_acc_mm = 0;
        g.vel_cms = u16::MAX;
        g.satellites = 255;
        let s = to_sample(&g, 0).unwrap();
        assert_eq!(s.h_acc_m, None);
        assert!(!s.vel_valid);
        assert_eq!(s.satellites, None);
    }

    #[test]
    fn latitude_out_of_range_is_rejected() {
        let mut g = raw();
        g.lat_e7 = 950_000_000;
        assert!(to_sample(&g, 0).is_err());
    }
}
