//! `mavnav decode FILE --out samples.csv [--raw]`: a tlog (or raw stream)
//! through the shared pipeline, as `replay` reads it, every released sample
//! into the samples CSV (`crate::output::samples_csv`, its schema), and the
//! pipeline's summary back.

use std::path::Path;

use anyhow::Context;

use crate::config::Config;
use crate::output::output_file;
use crate::output::samples_csv::SamplesCsv;
use crate::pipeline::{Event, Summary, replay_file};

/// `mavnav decode FILE --out samples.csv [--raw]`: replay `input` through the
/// shared pipeline and write every released sample to `out`.
pub fn run_decode(input: &Path, out: &Path, cfg: &Config, raw: bool) -> anyhow::Result<Summary> {
    let file = output_file::create_buffered(out)?;
    let mut csv =
        SamplesCsv::new(file).with_context(|| format!("cannot write {}", out.display()))?;
    let mut write_err: Option<std::io::Error> = None;
    let summary = replay_file(input, cfg, raw, |e| {
        if let (Event::Sample(s), None) = (e, &write_err)
            && let Err(err) = csv.write(s)
        {
            write_err = Some(err);
        }
    })?;
    if let Some(e) = write_err {
        return Err(e).with_context(|| format!("cannot write {}", out.display()));
    }
    let buffered = csv
        .finish()
        .with_context(|| format!("cannot write {}", out.display()))?;
    output_file::commit_buffered(buffered)?;
    Ok(summary)
}
