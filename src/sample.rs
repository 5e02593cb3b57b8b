//! Typed sensor samples in SI units: the contract between the decoder (which
//! turns MAVLink messages into these, converting units once, at the edge) and
//! everything downstream (time buffer, estimator, CSV writers).
//!
//! Conventions, everywhere in this crate:
//! - time: `time_us` is the autopilot's **boot clock** in microseconds, the
//!   time of validity of the measurement;
//! - body frame FRD (x forward, y right, z down), navigation frame NED;
//! - accelerometers report **specific force** (at rest, level: z ≈ −9.8 m/s²);
//! - SI units, except the magnetic field, kept in gauss (the unit both
//!   autopilots use and the one the world magnetic model is quoted in here);
//! - quaternions are Hamilton, `q_nb` rotates body FRD vectors into NED.

use nalgebra::{UnitQuaternion, Vector3};

/// One accelerometer + gyroscope sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    /// Boot time of validity, µs.
    pub time_us: u64,
    /// Specific force, body FRD, m/s².
    pub accel_mps2: Vector3<f64>,
    /// Angular rate of body w.r.t. inertial space, body FRD, rad/s.
    pub gyro_radps: Vector3<f64>,
    /// Sensor temperature, °C, when the message carries one.
    pub temperature_c: Option<f64>,
}

/// One magnetometer sample (only emitted when the sensor really produced a new one).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MagSample {
    /// Boot time of validity, µs.
    pub time_us: u64,
    /// Magnetic field, body FRD, gauss.
    pub field_gauss: Vector3<f64>,
}

/// One barometer sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaroSample {
    /// Boot time of validity, µs.
    pub time_us: u64,
    /// Static (absolute) pressure, Pa.
    pub pressure_pa: f64,
    /// Barometer temperature, °C, when known.
    pub temperature_c: Option<f64>,
}

/// One GNSS fix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsSample {
    /// Boot time of validity of the fix, µs (already mapped from UNIX time when
    /// the autopilot stamps GPS with UNIX time).
    pub time_us: u64,
    /// WGS-84 latitude, degrees.
    pub lat_deg: f64,
    /// WGS-84 longitude, degrees.
    pub lon_deg: f64,
    /// Altitude above mean sea level, m.
    pub alt_msl_m: f64,
    /// Horizontal velocity north, m/s (from ground speed and course over ground).
    pub vel_n_mps: f64,
    /// Horizontal velocity east, m/s.
    pub vel_e_mps: f64,
    /// Whether `vel_n_mps`/`vel_e_mps` are valid (`vel`/`cog` not "unknown").
    pub vel_valid: bool,
    /// Horizontal position accuracy (1σ as the receiver reports it), m; `None` = unknown.
    pub h_acc_m: Option<f64>,
    /// Vertical position accuracy, m; `None` = unknown.
    pub v_acc_m: Option<f64>,
    /// Speed accuracy, m/s; `None` = unknown.
    pub vel_acc_mps: Option<f64>,
    /// MAVLink `GPS_FIX_TYPE` (0 = no GPS, 1 = no fix, 2 = 2D, 3 = 3D, 4 = DGPS, 5/6 = RTK).
    pub fix_type: u8,
    /// Satellites used, `None` when unknown (255 on the wire).
    pub satellites: Option<u8>,
}

/// `MAV_LANDED_STATE` (EXTENDED_SYS_STATE), without `UNDEFINED` (which
/// says nothing and gives no sample).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LandedState {
    OnGround,
    InAir,
    Takeoff,
    Landing,
}

impl LandedState {
    /// Whether the vehicle is flying (taking off and landing included).
    pub fn in_air(self) -> bool {
        self != LandedState::OnGround
    }
}

/// What the autopilot says of the vehicle: its armed flag (HEARTBEAT), its
/// land detector's verdict (EXTENDED_SYS_STATE) or its navigation origin
/// (GPS_GLOBAL_ORIGIN). One message gives one of the three; none carries a
/// time stamp, so `time_us` is the boot time of the latest time-stamped
/// message before it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleStateSample {
    /// Boot time of the latest time-stamped message, µs.
    pub time_us: u64,
    /// HEARTBEAT `base_mode` & MAV_MODE_FLAG_SAFETY_ARMED.
    pub armed: Option<bool>,
    /// EXTENDED_SYS_STATE `landed_state`.
    pub landed: Option<LandedState>,
    /// GPS_GLOBAL_ORIGIN: where the autopilot's local NED frame is anchored.
    pub nav_origin: Option<NavOrigin>,
}

/// The autopilot's navigation origin (GPS_GLOBAL_ORIGIN, degrees and m MSL).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavOrigin {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_msl_m: f64,
}

/// The sensor a sample came from, for routing and counting.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum SensorKind {
    Imu,
    Mag,
    Baro,
    Gps,
    /// The autopilot's armed flag and landed state.
    Vehicle,
}

impl SensorKind {
    /// Every kind, in index order (the order of per-kind counter arrays).
    pub const ALL: [SensorKind; 5] = [
        SensorKind::Imu,
        SensorKind::Mag,
        SensorKind::Baro,
        SensorKind::Gps,
        SensorKind::Vehicle,
    ];
    /// How many kinds there are (the length of per-kind counter arrays).
    pub const COUNT: usize = SensorKind::ALL.len();

    /// The position in [`SensorKind::ALL`] and in per-kind counter arrays.
    pub fn index(self) -> usize {
        self as usize
    }

    /// The name used in CSV files and summaries.
    pub fn name(self) -> &'static str {
        match self {
            SensorKind::Imu => "imu",
            SensorKind::Mag => "mag",
            SensorKind::Baro => "baro",
            SensorKind::Gps => "gps",
            SensorKind::Vehicle => "vehicle",
        }
    }
}

/// Per-kind counters, in [`SensorKind::ALL`] order (indexed by
/// [`SensorKind::index`]).
pub type PerKind<T> = [T; SensorKind::COUNT];

/// Any sensor sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sample {
    Imu(ImuSample),
    Mag(MagSample),
    Baro(BaroSample),
    Gps(GpsSample),
    Vehicle(VehicleStateSample),
}

impl Sample {
    /// Boot time of validity, µs.
    pub fn time_us(&self) -> u64 {
        match self {
            Sample::Imu(s) => s.time_us,
            Sample::Mag(s) => s.time_us,
            Sample::Baro(s) => s.time_us,
            Sample::Gps(s) => s.time_us,
            Sample::Vehicle(s) => s.time_us,
        }
    }

    pub fn kind(&self) -> SensorKind {
        match self {
            Sample::Imu(_) => SensorKind::Imu,
            Sample::Mag(_) => SensorKind::Mag,
            Sample::Baro(_) => SensorKind::Baro,
            Sample::Gps(_) => SensorKind::Gps,
            Sample::Vehicle(_) => SensorKind::Vehicle,
        }
    }
}

/// The autopilot's own estimate, decoded for comparison in replay reports
/// (never fed to our estimator).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AutopilotEstimate {
    /// From `ATTITUDE_QUATERNION` (preferred) or `ATTITUDE`.
    Attitude {
        time_us: u64,
        q_nb: UnitQuaternion<f64>,
    },
    /// From `LOCAL_POSITION_NED`, relative to the autopilot's own origin.
    LocalPosition {
        time_us: u64,
        pos_ned_m: Vector3<f64>,
        vel_ned_mps: Vector3<f64>,
    },
    /// From `GPS_GLOBAL_ORIGIN`: the autopilot's local origin.
    Origin {
        lat_deg: f64,
        lon_deg: f64,
        alt_msl_m: f64,
    },
}
