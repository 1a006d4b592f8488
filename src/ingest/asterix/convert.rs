//! CAT048 records <-> the store's validated plots: units (1/256 NM, 360/2^16
//! deg, FL -> metres), validity bits, and which reports are not plots.
//! Validation is `model::plot_from_msg`'s, the same as the MCAP path's.

use crate::model::{self, ModelError, Plot, PlotMsg, SensorIdx};

use super::codec::cat048::{Cat048Record, Descriptor, FlightLevel, Mode3A};
use super::time::time_of_day_of;

pub const METRES_PER_NM: f64 = 1852.0;
pub const METRES_PER_FT: f64 = 0.3048;
/// One flight level is 100 ft.
pub const METRES_PER_FL: f64 = 100.0 * METRES_PER_FT;

/// Why a CAT048 record gives no plot.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlotError {
    #[error("no I048/010 data source identifier")]
    NoSource,
    #[error("no I048/140 time of day")]
    NoTime,
    #[error("no I048/040 measured position")]
    NoPosition,
    #[error("I048/020 TYP 0: no detection (an extrapolated position), not a plot")]
    NoDetection,
    #[error("I048/020 TST set: a test target report")]
    TestTarget,
    #[error("I048/020 SIM set: a simulated target report")]
    Simulated,
    #[error(transparent)]
    Model(#[from] ModelError),
}

/// The wire plot a CAT048 record stands for (what an MCAP recording would
/// carry), before validation.
///
/// - range: RHO / 256 NM, azimuth: THETA * 360 / 2^16 deg (already in [0, 360));
/// - height: I048/090 flight level * 100 ft, only if neither V (not
///   validated) nor G (garbled) is set;
/// - Mode 3/A: I048/070 only if neither V nor G is set (L, a code not
///   extracted this scan, is kept: it still names the aircraft);
/// - Mode S: I048/220;
/// - no elevation (CAT048 has none).
pub fn plot_msg_from_cat048(
    rec: &Cat048Record,
    absolute_time_ns: i64,
) -> Result<PlotMsg, PlotError> {
    if let Some(d) = rec.descriptor {
        if d.typ == 0 {
            return Err(PlotError::NoDetection);
        }
        if d.tst {
            return Err(PlotError::TestTarget);
        }
        if d.sim {
            return Err(PlotError::Simulated);
        }
    }
    let (Some(rho), Some(theta)) = (rec.rho, rec.theta) else {
        return Err(PlotError::NoPosition);
    };
    Ok(PlotMsg {
        sensor: None,
        time_ns: absolute_time_ns,
        range_m: rho as f64 / 256.0 * METRES_PER_NM,
        azimuth_deg: theta as f64 * (360.0 / 65536.0),
        height_m: rec
            .flight_level
            .filter(|f| !f.v && !f.g)
            .map(|f| f.fl() * METRES_PER_FL),
        elevation_deg: None,
        mode3a: rec
            .mode3a
            .filter(|m| !m.v && !m.g)
            .map(|m| model::format_mode3a(m.code)),
        mode_s: rec.aircraft_address.map(model::format_mode_s),
    })
}

/// A validated plot from a CAT048 record whose time of day has been
/// resolved to `absolute_time_ns`.
pub fn plot_from_cat048(
    rec: &Cat048Record,
    sensor: SensorIdx,
    sensor_id: &str,
    absolute_time_ns: i64,
) -> Result<Plot, PlotError> {
    let msg = plot_msg_from_cat048(rec, absolute_time_ns)?;
    Ok(model::plot_from_msg(&msg, sensor_id, sensor)?)
}

/// Why a plot cannot be written as CAT048.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EncodeError {
    #[error("range {0} m is beyond the 256 NM of I048/040")]
    RangeTooLong(f64),
    #[error("{field} {value} cannot be encoded")]
    NotEncodable { field: &'static str, value: String },
    #[error("sensor {0} has no SAC/SIC in the ASTERIX map")]
    UnmappedSensor(String),
}

/// The CAT048 record of a plot, quantised to the wire's resolution
/// (range 1/256 NM, azimuth 360/2^16 deg, time 1/128 s, height 25 ft).
/// TYP: Mode S roll-call if the plot has a Mode S address, SSR if it has a
/// code or a height, else PSR. An elevation is not carried.
pub fn cat048_from_plot(sac: u8, sic: u8, plot: &Plot) -> Result<Cat048Record, EncodeError> {
    let not = |field, value: f64| EncodeError::NotEncodable {
        field,
        value: value.to_string(),
    };
    if !plot.range_m.is_finite() || plot.range_m < 0.0 {
        return Err(not("range_m", plot.range_m));
    }
    let rho = (plot.range_m / METRES_PER_NM * 256.0).round();
    if rho > u16::MAX as f64 {
        return Err(EncodeError::RangeTooLong(plot.range_m));
    }
    if !plot.azimuth_deg.is_finite() {
        return Err(not("azimuth_deg", plot.azimuth_deg));
    }
    let theta = (plot.azimuth_deg.rem_euclid(360.0) / 360.0 * 65536.0).round() as u32 % 65536;
    let flight_level = match plot.height_m {
        Some(h) => {
            let q = (h / (METRES_PER_FL / 4.0)).round();
            if !q.is_finite() || !(-8192.0..=8191.0).contains(&q) {
                return Err(not("height_m", h));
            }
            Some(FlightLevel {
                quarter_fl: q as i16,
                v: false,
                g: false,
            })
        }
        None => None,
    };
    let typ = if plot.mode_s.is_some() {
        5
    } else if plot.mode3a.is_some() || plot.height_m.is_some() {
        2
    } else {
        1
    };
    Ok(Cat048Record {
        source: Some((sac, sic)),
        time_of_day: Some(time_of_day_of(plot.time_ns)),
        descriptor: Some(Descriptor {
            typ,
            ..Descriptor::default()
        }),
        rho: Some(rho as u16),
        theta: Some(theta as u16),
        mode3a: plot.mode3a.map(|c| Mode3A {
            code: c & 0o7777,
            ..Mode3A::default()
        }),
        flight_level,
        aircraft_address: plot.mode_s.map(|a| a & 0xFF_FFFF),
        ..Cat048Record::default()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ingest::asterix::time::{TimeResolver, NS_PER_TOD_LSB};

    fn plot() -> Plot {
        let msg = PlotMsg {
            sensor: None,
            time_ns: 1_714_521_600_123_456_789,
            range_m: 123_456.7,
            azimuth_deg: 359.999,
            height_m: Some(10_363.2),
            elevation_deg: None,
            mode3a: Some("7612".into()),
            mode_s: Some("3C6A1F".into()),
        };
        model::plot_from_msg(&msg, "R1", 3).unwrap()
    }

    #[test]
    fn units_and_quantisation() {
        let p = plot();
        let rec = cat048_from_plot(1, 2, &p).unwrap();
        // 359.999 deg rounds up to a full turn: THETA wraps to 0.
        assert_eq!(rec.theta, Some(0));
        let t = TimeResolver::new(None)
            .resolve(rec.time_of_day.unwrap(), Some(p.time_ns))
            .unwrap();
        let back = plot_from_cat048(&rec, 3, "R1", t).unwrap();
        let half_rho = METRES_PER_NM / 512.0;
        assert!(
            (back.range_m - p.range_m).abs() <= half_rho,
            "{} {}",
            back.range_m,
            p.range_m
        );
        assert!((back.time_ns - p.time_ns).abs() <= NS_PER_TOD_LSB / 2);
        assert!((back.height_m.unwrap() - p.height_m.unwrap()).abs() <= 25.0 * METRES_PER_FT / 2.0);
        assert_eq!(
            (back.mode3a, back.mode_s, back.sensor),
            (p.mode3a, p.mode_s, 3)
        );
        assert_eq!(
            back.plot_id,
            model::plot_id_of("R1", back.time_ns, back.range_m, back.azimuth_deg)
        );
        // FL 330 is exactly 10058.4 m.
        let fl = FlightLevel {
            quarter_fl: 1320,
            v: false,
            g: false,
        };
        let r = Cat048Record {
            flight_level: Some(fl),
            ..rec
        };
        assert_eq!(
            plot_msg_from_cat048(&r, 0).unwrap().height_m,
            Some(330.0 * 30.48)
        );
    }

    #[test]
    fn what_is_not_a_plot() {
        let rec = cat048_from_plot(1, 2, &plot()).unwrap();
        let with = |f: &dyn Fn(&mut Descriptor)| {
            let mut d = rec.descriptor.unwrap();
            f(&mut d);
            plot_from_cat048(
                &Cat048Record {
                    descriptor: Some(d),
                    ..rec
                },
                0,
                "R1",
                5,
            )
        };
        assert_eq!(with(&|d| d.typ = 0), Err(PlotError::NoDetection));
        assert_eq!(with(&|d| d.tst = true), Err(PlotError::TestTarget));
        assert_eq!(with(&|d| d.sim = true), Err(PlotError::Simulated));
        assert!(with(&|d| d.rab = true).is_ok());
        let no_pos = Cat048Record {
            rho: None,
            theta: None,
            ..rec
        };
        assert_eq!(
            plot_from_cat048(&no_pos, 0, "R1", 5),
            Err(PlotError::NoPosition)
        );
        let zero = Cat048Record {
            rho: Some(0),
            ..rec
        };
        assert!(matches!(
            plot_from_cat048(&zero, 0, "R1", 5),
            Err(PlotError::Model(_))
        ));
        // Doubtful codes and heights are dropped, the plot kept.
        let doubt = Cat048Record {
            mode3a: Some(Mode3A {
                code: 0o1234,
                g: true,
                ..Default::default()
            }),
            flight_level: Some(FlightLevel {
                quarter_fl: 400,
                v: true,
                g: false,
            }),
            ..rec
        };
        let p = plot_from_cat048(&doubt, 0, "R1", 5).unwrap();
        assert_eq!((p.mode3a, p.height_m), (None, None));
        // FL 2000 is out of the contract's height range: not a plot.
        let high = Cat048Record {
            flight_level: Some(FlightLevel {
                quarter_fl: 8000,
                v: false,
                g: false,
            }),
            ..rec
        };
        assert!(matches!(
            plot_from_cat048(&high, 0, "R1", 5),
            Err(PlotError::Model(_))
        ));
    }

    #[test]
    fn encode_limits() {
        let mut p = plot();
        p.range_m = 256.0 * METRES_PER_NM;
        assert!(matches!(
            cat048_from_plot(1, 2, &p),
            Err(EncodeError::RangeTooLong(_))
        ));
        p.range_m = 1000.0;
        p.height_m = Some(80_000.0);
        assert!(cat048_from_plot(1, 2, &p).is_err());
    }
}
