//! Rebuilding a recording cut short by a crash (`daq recover`).
//!
//! The input is read record by record; every complete record up to the first one
//! that is cut off is kept (chunks whose CRC or compression is broken are skipped and
//! counted), message payloads are copied byte for byte with their schema and channel
//! ids, chunk boundaries are kept (so each chunk still holds at most one second), and
//! the `mcap` writer adds what a clean close would have written: data end, summary,
//! statistics, chunk and message indexes, footer. Output is written to
//! `G.partial` and renamed to `G` when complete, so a crash during recovery leaves
//! nothing that looks finished.

use super::error::{panic_text, RecordingError};
use super::mcap_read::{
    decompress_chunk, op, parse_attachment, parse_channel, parse_message, parse_metadata, parse_schema, OpenProblem,
    Records, Scanner, Step,
};
use super::writer::{commit, open_mcap, ACTIVE_SUFFIX};
use std::collections::HashSet;
use std::path::{Path, PathBuf};

/// What [`recover`] did.
#[derive(Clone, Debug, PartialEq)]
pub struct RecoverReport {
    /// The damaged file.
    pub input: PathBuf,
    /// The rebuilt file.
    pub output: PathBuf,
    /// Messages kept.
    pub messages: u64,
    /// Chunks kept.
    pub chunks: u64,
    /// Chunks dropped because they were corrupt.
    pub chunks_skipped: u64,
    /// Messages dropped because their channel was never defined.
    pub orphan_messages: u64,
    /// Where the input stops being readable (`None`: it was complete).
    pub truncated_at: Option<u64>,
    /// Bytes after that point (lost).
    pub bytes_dropped: u64,
    /// Attachments kept.
    pub attachments: u64,
    /// Metadata records kept.
    pub metadata: u64,
}

/// Default output of `daq recover F.mcap.active`: `F.mcap`.
pub fn default_output(input: &Path) -> Option<PathBuf> {
    let s = input.to_str()?;
    s.strip_suffix(ACTIVE_SUFFIX).filter(|s| !s.is_empty()).map(PathBuf::from)
}

/// Rebuilds `input` into `output` (default: `input` without `.active`). Refuses to
/// overwrite an existing file.
pub fn recover(input: &Path, output: Option<&Path>) -> Result<RecoverReport, RecordingError> {
    let output = match output {
        Some(o) => o.to_path_buf(),
        None => default_output(input).ok_or_else(|| RecordingError::InvalidInput {
            file: input.into(),
            detail: "the name does not end in `.active`; say where the rebuilt recording goes with --out".into(),
        })?,
    };
    if output == input {
        return Err(RecordingError::InvalidInput {
            file: input.into(),
            detail: "--out is the input itself; the damaged file is never overwritten".into(),
        });
    }
    if output.exists() {
        return Err(RecordingError::AlreadyExists {
            file: output,
            hint: "recover never overwrites; remove it or choose another --out".into(),
        });
    }
    let r = std::panic::catch_unwind(|| rebuild(input, &output));
    match r {
        Ok(r) => r,
        Err(p) => {
            Err(RecordingError::Internal { file: input.into(), detail: format!("mcap writer: {}", panic_text(&*p)) })
        }
    }
}

fn rebuild(input: &Path, output: &Path) -> Result<RecoverReport, RecordingError> {
    let mut sc = match Scanner::open(input) {
        Ok(s) => s,
        Err(OpenProblem::Io(e)) => return Err(RecordingError::io(input, e)),
        Err(OpenProblem::NotMcap) => return Err(RecordingError::NotMcap { file: input.into() }),
        Err(OpenProblem::TooShort) => {
            return Err(RecordingError::Truncated {
                file: input.into(),
                offset: 0,
                len: std::fs::metadata(input).map(|m| m.len()).unwrap_or(0),
                detail: "ends inside the leading magic (nothing to recover)".into(),
                kept: 0,
            })
        }
    };
    let mut tmp_name = output.as_os_str().to_owned();
    tmp_name.push(".partial");
    let tmp = PathBuf::from(tmp_name);
    let _ = std::fs::remove_file(&tmp);
    let (mut w, sync) = open_mcap(&tmp, 3)?;
    let werr = |e: mcap::McapError| RecordingError::Mcap { file: tmp.clone(), source: e };
    let mut report = RecoverReport {
        input: input.into(),
        output: output.into(),
        messages: 0,
        chunks: 0,
        chunks_skipped: 0,
        orphan_messages: 0,
        truncated_at: None,
        bytes_dropped: 0,
        attachments: 0,
        metadata: 0,
    };
    let mut schemas: HashSet<u16> = HashSet::new();
    let mut channels: HashSet<u16> = HashSet::new();
    let mut buf = Vec::new();
    let mut scratch = Vec::new();
    let mut dctx = None;
    let mut loose_first: Option<u64> = None;

    // One record (top level or inside a chunk) into the writer.
    let mut put = |w: &mut super::writer::McapSink,
                   opc: u8,
                   body: &[u8],
                   report: &mut RecoverReport,
                   loose: bool,
                   loose_first: &mut Option<u64>|
     -> Result<(), RecordingError> {
        match opc {
            op::SCHEMA => {
                if let Ok(s) = parse_schema(body) {
                    if s.id != 0 && schemas.insert(s.id) {
                        w.add_schema_with_id(s.id, &s.name, &s.encoding, &s.data).map_err(werr)?;
                    }
                }
            }
            op::CHANNEL => {
                if let Ok(c) = parse_channel(body) {
                    let schema_ok = c.schema_id == 0 || schemas.contains(&c.schema_id);
                    if schema_ok && channels.insert(c.id) {
                        w.add_channel_with_id(c.id, c.schema_id, &c.topic, &c.message_encoding, &c.metadata)
                            .map_err(werr)?;
                    }
                }
            }
            op::MESSAGE => {
                if let Ok(m) = parse_message(body) {
                    if !channels.contains(&m.channel_id) {
                        report.orphan_messages += 1;
                        return Ok(());
                    }
                    if loose {
                        match *loose_first {
                            Some(t0) if m.log_time >= t0.saturating_add(1_000_000_000) => {
                                w.flush().map_err(werr)?;
                                report.chunks += 1;
                                *loose_first = Some(m.log_time);
                            }
                            None => *loose_first = Some(m.log_time),
                            _ => {}
                        }
                    }
                    let header = mcap::records::MessageHeader {
                        channel_id: m.channel_id,
                        sequence: m.sequence,
                        log_time: m.log_time,
                        publish_time: m.publish_time,
                    };
                    w.write_to_known_channel(&header, m.data).map_err(werr)?;
                    report.messages += 1;
                }
            }
            _ => {}
        }
        Ok(())
    };

    loop {
        let step = sc.next(&mut buf).map_err(|e| RecordingError::io(input, e))?;
        let opc = match step {
            Step::Record { op, .. } => op,
            Step::End => break,
            Step::Truncated { offset, .. } => {
                report.truncated_at = Some(offset);
                report.bytes_dropped = sc.len - offset;
                break;
            }
        };
        if opc != op::MESSAGE && loose_first.take().is_some() {
            w.flush().map_err(werr)?;
            report.chunks += 1;
        }
        match opc {
            op::SCHEMA | op::CHANNEL | op::MESSAGE => put(&mut w, opc, &buf, &mut report, true, &mut loose_first)?,
            op::CHUNK => match decompress_chunk(&buf, &mut scratch, &mut dctx) {
                Ok(_) => {
                    let mut intact = true;
                    for r in Records::new(&scratch) {
                        match r {
                            Ok((_, o, body)) => put(&mut w, o, body, &mut report, false, &mut loose_first)?,
                            Err(_) => {
                                intact = false;
                                break;
                            }
                        }
                    }
                    w.flush().map_err(werr)?;
                    if intact {
                        report.chunks += 1;
                    } else {
                        report.chunks_skipped += 1;
                    }
                }
                Err(_) => report.chunks_skipped += 1,
            },
            op::ATTACHMENT => {
                if let Ok(a) = parse_attachment(&buf) {
                    w.attach(&mcap::Attachment {
                        log_time: a.log_time,
                        create_time: a.create_time,
                        name: a.name,
                        media_type: a.media_type,
                        data: std::borrow::Cow::Owned(a.data),
                    })
                    .map_err(werr)?;
                    report.attachments += 1;
                }
            }
            op::METADATA => {
                if let Ok(m) = parse_metadata(&buf) {
                    w.write_metadata(&mcap::records::Metadata { name: m.name, metadata: m.map }).map_err(werr)?;
                    report.metadata += 1;
                }
            }
            // The summary section follows: the writer makes a new one.
            op::DATA_END => break,
            _ => {}
        }
    }
    if loose_first.is_some() {
        report.chunks += 1;
    }
    w.finish().map_err(werr)?;
    drop(w);
    commit(&sync, &tmp, output)?;
    Ok(report)
}

/// For the daemon at start-up: recovers every `*.mcap.active` left in `dir` by a run
/// that did not finish into `*.mcap`, then renames the damaged file to
/// `*.mcap.crashed` (kept for inspection, not picked up again). A leftover whose
/// `*.mcap` already exists is left alone and reported as an error.
pub fn recover_leftovers(dir: &Path) -> Result<Vec<Result<RecoverReport, RecordingError>>, RecordingError> {
    let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| RecordingError::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.to_str().is_some_and(|s| s.ends_with(".mcap.active")) && p.is_file())
        .collect();
    found.sort();
    Ok(found
        .into_iter()
        .map(|p| {
            let report = recover(&p, None)?;
            let crashed = PathBuf::from(format!("{}.crashed", report.output.display()));
            std::fs::rename(&p, &crashed).map_err(|e| RecordingError::io(&p, e))?;
            Ok(report)
        })
        .collect())
}
