//! Feed `run_allan` from a tlog through the normal decoder, streaming: the
//! pipeline runs on its own thread and hands samples over a bounded channel,
//! so memory stays bounded however long the recording.

use std::path::Path;
use std::sync::mpsc::sync_channel;

use super::analysis::{AllanOptions, AllanReport};
use super::analyzer::run_allan;
use crate::config::Config;
use crate::pipeline::{Event, Summary, replay_file};

/// Analyse the samples of a static tlog (any flavour, the configured instance).
pub fn allan_from_tlog(
    path: &Path,
    cfg: &Config,
    raw: bool,
    opts: &AllanOptions,
) -> anyhow::Result<(AllanReport, Summary)> {
    let (tx, rx) = sync_channel(4096);
    let path_owned = path.to_path_buf();
    let cfg_owned = cfg.clone();
    let kind = opts.sensor.kind();
    let producer = std::thread::spawn(move || {
        replay_file(&path_owned, &cfg_owned, raw, |ev| {
            if let Event::Sample(s) = ev
                && s.kind() == kind
            {
                // A closed receiver means the analysis stopped (an error): stop feeding.
                let _ = tx.send(*s);
            }
        })
    });
    let report = run_allan(rx, opts);
    let summary = producer
        .join()
        .map_err(|_| anyhow::anyhow!("the decoder thread panicked"))??;
    Ok((report?, summary))
}
