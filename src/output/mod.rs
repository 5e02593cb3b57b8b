//! Where estimates leave the program: CSV files (replay) and MAVLink (live).

pub mod estimates_csv;
pub mod odometry;
