//! Column names of the replay's Parquet tables (docs/run-format.md): the
//! sink that writes them and every reader use these, so a rename is one
//! edit here.

/// `tracks.parquet`: one row per track update, in file order.
pub mod tracks {
    pub const TRACK_ID: &str = "track_id";
    pub const TIME_NS: &str = "time_ns";
    pub const X_M: &str = "x_m";
    pub const Y_M: &str = "y_m";
    pub const VX_MPS: &str = "vx_mps";
    pub const VY_MPS: &str = "vy_mps";
    /// Null while the track has no measured height.
    pub const ALT_M: &str = "alt_m";
    pub const ALT_RATE_MPS: &str = "alt_rate_mps";
    /// The height's standard error (m), null with `alt_m`.
    pub const ALT_SIGMA_M: &str = "alt_sigma_m";
    /// Where the height comes from: `mode_c`, `radar_3d` or `none`.
    pub const ALT_SOURCE: &str = "alt_source";
    pub const P_XX: &str = "p_xx";
    pub const P_XY: &str = "p_xy";
    pub const P_YY: &str = "p_yy";
    pub const P_VXVX: &str = "p_vxvx";
    pub const P_VYVY: &str = "p_vyvy";
    pub const MODE_CV: &str = "mode_cv";
    pub const MODE_TURN: &str = "mode_turn";
    pub const SENSOR: &str = "sensor";
    pub const PLOT_ID: &str = "plot_id";
    pub const CONFIRMED: &str = "confirmed";
    pub const LAT_DEG: &str = "lat_deg";
    pub const LON_DEG: &str = "lon_deg";
    pub const MODE3A: &str = "mode3a";
    pub const MODE_S: &str = "mode_s";
    /// Aircraft the track holds by its detections per scan (1 alone).
    pub const GROUP_SIZE: &str = "group_size";
}

/// `associations.parquet`: one row per plot and what became of it.
pub mod associations {
    pub const PLOT_ID: &str = "plot_id";
    pub const SENSOR: &str = "sensor";
    pub const TIME_NS: &str = "time_ns";
    pub const TRACK_ID: &str = "track_id";
    pub const OUTCOME: &str = "outcome";
    pub const DISTANCE2: &str = "distance2";
}

/// `residuals.parquet`: one row per deviation the bias control used.
pub mod residuals {
    pub const PLOT_ID: &str = "plot_id";
    pub const TRACK_ID: &str = "track_id";
    pub const SENSOR: &str = "sensor";
    pub const TIME_NS: &str = "time_ns";
    pub const DX_M: &str = "dx_m";
    pub const DY_M: &str = "dy_m";
    pub const D_RANGE_M: &str = "d_range_m";
    pub const D_AZIMUTH_DEG: &str = "d_azimuth_deg";
    pub const S_XX: &str = "s_xx";
    pub const S_XY: &str = "s_xy";
    pub const S_YY: &str = "s_yy";
    pub const RANGE_M: &str = "range_m";
    pub const AZIMUTH_DEG: &str = "azimuth_deg";
    pub const MANEUVERING: &str = "maneuvering";
}
