//! Writers of what leaves mavnav: CSV files (decoded samples, estimates) and
//! the MAVLink messages sent to the autopilot.

pub mod csv_number;
pub mod estimates_csv;
pub mod odometry;
pub mod options;
pub mod output_file;
pub mod samples_csv;
pub mod summary_json;
