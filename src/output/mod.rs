//! Writers of what leaves mavnav: CSV files (decoded samples; estimates are
//! the estimator's) and, live, MAVLink (see `link`).

pub mod samples_csv;
