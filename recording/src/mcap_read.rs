//! A small, bounds-checked MCAP record reader.
//!
//! Why not the `mcap` crate's readers: they need the whole file in memory or a
//! record-length limit set from outside to avoid panicking on a killed file, and they
//! cannot say *where* a file stops being readable. This reader never indexes past a
//! buffer (every read is checked and turns into a [`Step::Truncated`] or a parse
//! error with the byte offset), never allocates more than the file holds (record
//! lengths are checked against the file size before reading, chunk sizes against
//! [`MAX_CHUNK_UNCOMPRESSED`]), validates chunk and attachment CRCs, and hands chunk
//! bodies out whole so they can be decoded on several threads. Writing stays with the
//! `mcap` crate.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};

/// MCAP magic, at both ends of a file.
pub(crate) const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Largest uncompressed chunk accepted (a corrupt header cannot make us allocate more).
pub(crate) const MAX_CHUNK_UNCOMPRESSED: u64 = 1 << 31;

/// Record opcodes.
pub(crate) mod op {
    pub const HEADER: u8 = 0x01;
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const ATTACHMENT: u8 = 0x09;
    pub const STATISTICS: u8 = 0x0B;
    pub const METADATA: u8 = 0x0C;
    pub const DATA_END: u8 = 0x0F;
}

/// Human name of an opcode, for messages.
pub(crate) fn op_name(op: u8) -> &'static str {
    match op {
        0x01 => "Header",
        0x02 => "Footer",
        0x03 => "Schema",
        0x04 => "Channel",
        0x05 => "Message",
        0x06 => "Chunk",
        0x07 => "MessageIndex",
        0x08 => "ChunkIndex",
        0x09 => "Attachment",
        0x0A => "AttachmentIndex",
        0x0B => "Statistics",
        0x0C => "Metadata",
        0x0D => "MetadataIndex",
        0x0E => "SummaryOffset",
        0x0F => "DataEnd",
        _ => "unknown",
    }
}

/// Bounds-checked little-endian cursor; errors are short descriptions.
pub(crate) struct Cur<'a> {
    b: &'a [u8],
    pos: usize,
}

pub(crate) type PResult<T> = Result<T, String>;

impl<'a> Cur<'a> {
    pub(crate) fn new(b: &'a [u8]) -> Self {
        Cur { b, pos: 0 }
    }
    fn take(&mut self, n: usize, what: &str) -> PResult<&'a [u8]> {
        match self.pos.checked_add(n) {
            Some(end) if end <= self.b.len() => {
                let s = &self.b[self.pos..end];
                self.pos = end;
                Ok(s)
            }
            _ => Err(format!("{what} runs past the end of its record")),
        }
    }
    fn u16(&mut self, what: &str) -> PResult<u16> {
        let s = self.take(2, what)?;
        Ok(u16::from_le_bytes([s[0], s[1]]))
    }
    fn u32(&mut self, what: &str) -> PResult<u32> {
        let s = self.take(4, what)?;
        Ok(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    }
    fn u64(&mut self, what: &str) -> PResult<u64> {
        let s = self.take(8, what)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(s);
        Ok(u64::from_le_bytes(a))
    }
    pub(crate) fn string(&mut self, what: &str) -> PResult<String> {
        let n = self.u32(what)? as usize;
        let s = self.take(n, what)?;
        String::from_utf8(s.to_vec()).map_err(|_| format!("{what} is not valid UTF-8"))
    }
    fn bytes32(&mut self, what: &str) -> PResult<&'a [u8]> {
        let n = self.u32(what)? as usize;
        self.take(n, what)
    }
    fn bytes64(&mut self, what: &str) -> PResult<&'a [u8]> {
        let n = self.u64(what)?;
        let n = usize::try_from(n).map_err(|_| format!("{what} is too long"))?;
        self.take(n, what)
    }
    fn map(&mut self, what: &str) -> PResult<BTreeMap<String, String>> {
        let bytes = self.bytes32(what)?;
        let mut c = Cur::new(bytes);
        let mut m = BTreeMap::new();
        while c.pos < c.b.len() {
            let k = c.string(what)?;
            let v = c.string(what)?;
            m.insert(k, v);
        }
        Ok(m)
    }
    fn rest(&mut self) -> &'a [u8] {
        let s = &self.b[self.pos..];
        self.pos = self.b.len();
        s
    }
}

/// A Schema record.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct SchemaRec {
    pub id: u16,
    pub name: String,
    pub encoding: String,
    pub data: Vec<u8>,
}

/// A Channel record.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct ChannelRec {
    pub id: u16,
    pub schema_id: u16,
    pub topic: String,
    pub message_encoding: String,
    pub metadata: BTreeMap<String, String>,
}

/// A Message record (payload borrowed).
#[derive(Clone, Copy, Debug)]
pub(crate) struct MessageRec<'a> {
    pub channel_id: u16,
    pub sequence: u32,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: &'a [u8],
}

/// An Attachment record.
#[derive(Clone, Debug)]
pub(crate) struct AttachmentRec {
    pub log_time: u64,
    pub create_time: u64,
    pub name: String,
    pub media_type: String,
    pub data: Vec<u8>,
}

/// A Metadata record.
#[derive(Clone, Debug)]
pub(crate) struct MetadataRec {
    pub name: String,
    pub map: BTreeMap<String, String>,
}

pub(crate) fn parse_schema(body: &[u8]) -> PResult<SchemaRec> {
    let mut c = Cur::new(body);
    Ok(SchemaRec {
        id: c.u16("schema id")?,
        name: c.string("schema name")?,
        encoding: c.string("schema encoding")?,
        data: c.bytes32("schema data")?.to_vec(),
    })
}

pub(crate) fn parse_channel(body: &[u8]) -> PResult<ChannelRec> {
    let mut c = Cur::new(body);
    Ok(ChannelRec {
        id: c.u16("channel id")?,
        schema_id: c.u16("channel schema id")?,
        topic: c.string("channel topic")?,
        message_encoding: c.string("channel message encoding")?,
        metadata: c.map("channel metadata")?,
    })
}

pub(crate) fn parse_message(body: &[u8]) -> PResult<MessageRec<'_>> {
    let mut c = Cur::new(body);
    Ok(MessageRec {
        channel_id: c.u16("message channel id")?,
        sequence: c.u32("message sequence")?,
        log_time: c.u64("message log time")?,
        publish_time: c.u64("message publish time")?,
        data: c.rest(),
    })
}

pub(crate) fn parse_attachment(body: &[u8]) -> PResult<AttachmentRec> {
    let mut c = Cur::new(body);
    let log_time = c.u64("attachment log time")?;
    let create_time = c.u64("attachment create time")?;
    let name = c.string("attachment name")?;
    let media_type = c.string("attachment media type")?;
    let data = c.bytes64("attachment data")?;
    let crc_end = c.pos;
    let crc = c.u32("attachment crc")?;
    if crc != 0 {
        let calc = crc32fast::hash(&body[..crc_end]);
        if calc != crc {
            return Err(format!("attachment `{name}`: CRC mismatch (stored {crc:08x}, computed {calc:08x})"));
        }
    }
    Ok(AttachmentRec { log_time, create_time, name, media_type, data: data.to_vec() })
}

/// Message count per channel id, from a Statistics record.
pub(crate) fn parse_statistics(body: &[u8]) -> PResult<BTreeMap<u16, u64>> {
    let mut c = Cur::new(body);
    c.u64("statistics")?; // message_count
    c.u16("statistics")?; // schema_count
    c.u32("statistics")?; // channel_count
    c.u32("statistics")?; // attachment_count
    c.u32("statistics")?; // metadata_count
    c.u32("statistics")?; // chunk_count
    c.u64("statistics")?; // message_start_time
    c.u64("statistics")?; // message_end_time
    let map = c.bytes32("statistics channel counts")?;
    let mut m = Cur::new(map);
    let mut out = BTreeMap::new();
    while m.pos < m.b.len() {
        let id = m.u16("statistics channel counts")?;
        out.insert(id, m.u64("statistics channel counts")?);
    }
    Ok(out)
}

pub(crate) fn parse_metadata(body: &[u8]) -> PResult<MetadataRec> {
    let mut c = Cur::new(body);
    Ok(MetadataRec { name: c.string("metadata name")?, map: c.map("metadata map")? })
}

/// Decompresses a Chunk record body into `out` (cleared first) and checks its CRC.
/// Returns the chunk's compression name.
pub(crate) fn decompress_chunk(
    body: &[u8],
    out: &mut Vec<u8>,
    dctx: &mut Option<zstd::bulk::Decompressor<'static>>,
) -> PResult<String> {
    let mut c = Cur::new(body);
    let _start = c.u64("chunk start time")?;
    let _end = c.u64("chunk end time")?;
    let usize_ = c.u64("chunk uncompressed size")?;
    let crc = c.u32("chunk crc")?;
    let compression = c.string("chunk compression")?;
    let data = c.bytes64("chunk records")?;
    if usize_ > MAX_CHUNK_UNCOMPRESSED {
        return Err(format!("chunk claims {usize_} uncompressed bytes (limit {MAX_CHUNK_UNCOMPRESSED})"));
    }
    out.clear();
    match compression.as_str() {
        "" => out.extend_from_slice(data),
        "zstd" => {
            out.reserve(usize_ as usize);
            if dctx.is_none() {
                *dctx = Some(
                    zstd::bulk::Decompressor::new().map_err(|e| format!("zstd: cannot start a decompressor: {e}"))?,
                );
            }
            if let Some(d) = dctx.as_mut() {
                d.decompress_to_buffer(data, out).map_err(|e| format!("zstd data is corrupt: {e}"))?;
            }
        }
        other => return Err(format!("chunk compression {other:?} is not supported (recordings use zstd)")),
    }
    if out.len() as u64 != usize_ {
        return Err(format!("chunk decompressed to {} bytes, header says {usize_}", out.len()));
    }
    if crc != 0 {
        let calc = crc32fast::hash(out);
        if calc != crc {
            return Err(format!("chunk CRC mismatch (stored {crc:08x}, computed {calc:08x})"));
        }
    }
    Ok(compression)
}

/// Iterates the records inside decompressed chunk data: `(offset, opcode, body)`.
pub(crate) struct Records<'a> {
    b: &'a [u8],
    pos: usize,
}

impl<'a> Records<'a> {
    pub(crate) fn new(b: &'a [u8]) -> Self {
        Records { b, pos: 0 }
    }
}

impl<'a> Iterator for Records<'a> {
    type Item = PResult<(usize, u8, &'a [u8])>;
    fn next(&mut self) -> Option<Self::Item> {
        if self.pos >= self.b.len() {
            return None;
        }
        let at = self.pos;
        let rest = &self.b[self.pos..];
        if rest.len() < 9 {
            self.pos = self.b.len();
            return Some(Err(format!("record header at chunk offset {at} is cut off")));
        }
        let op = rest[0];
        let mut l = [0u8; 8];
        l.copy_from_slice(&rest[1..9]);
        let len = u64::from_le_bytes(l);
        if len > (rest.len() - 9) as u64 {
            self.pos = self.b.len();
            return Some(Err(format!(
                "{} record at chunk offset {at} claims {len} bytes, chunk has {}",
                op_name(op),
                rest.len() - 9
            )));
        }
        let body = &rest[9..9 + len as usize];
        self.pos += 9 + len as usize;
        Some(Ok((at, op, body)))
    }
}

/// What the file scanner found next.
pub(crate) enum Step {
    /// A record: its byte offset, opcode and body (in the scanner's buffer).
    Record { offset: u64, op: u8 },
    /// A Footer followed by the closing magic: the file is complete.
    End,
    /// The file stops before the end of a record, or without a footer.
    Truncated { offset: u64, detail: String },
}

/// Reads a file record by record.
pub(crate) struct Scanner {
    r: BufReader<File>,
    pub(crate) len: u64,
    pub(crate) pos: u64,
}

/// Opening problems the caller turns into typed errors.
pub(crate) enum OpenProblem {
    Io(std::io::Error),
    /// Shorter than the magic, but a prefix of it.
    TooShort,
    NotMcap,
}

impl Scanner {
    /// Opens `file` and checks the leading magic.
    pub(crate) fn open(path: &std::path::Path) -> Result<Scanner, OpenProblem> {
        let file = File::open(path).map_err(OpenProblem::Io)?;
        let len = file.metadata().map_err(OpenProblem::Io)?.len();
        let mut r = BufReader::with_capacity(1 << 16, file);
        let mut head = [0u8; 8];
        let n = read_up_to(&mut r, &mut head).map_err(OpenProblem::Io)?;
        if n < 8 {
            return Err(if head[..n] == MAGIC[..n] { OpenProblem::TooShort } else { OpenProblem::NotMcap });
        }
        if &head != MAGIC {
            return Err(OpenProblem::NotMcap);
        }
        Ok(Scanner { r, len, pos: 8 })
    }

    /// Reads the next record into `buf`.
    pub(crate) fn next(&mut self, buf: &mut Vec<u8>) -> std::io::Result<Step> {
        let offset = self.pos;
        let remaining = self.len - self.pos;
        if remaining == 0 {
            return Ok(Step::Truncated { offset, detail: "ends after a complete record, without a footer".into() });
        }
        if remaining < 9 {
            return Ok(Step::Truncated { offset, detail: "ends inside a record header".into() });
        }
        let mut h = [0u8; 9];
        self.r.read_exact(&mut h)?;
        let op = h[0];
        let mut l = [0u8; 8];
        l.copy_from_slice(&h[1..]);
        let len = u64::from_le_bytes(l);
        if len > remaining - 9 {
            return Ok(Step::Truncated {
                offset,
                detail: format!(
                    "ends inside a {} record (it needs {} bytes, {} are left)",
                    op_name(op),
                    len,
                    remaining - 9
                ),
            });
        }
        buf.clear();
        // `len` is at most what the file still holds (checked above).
        buf.reserve(len as usize);
        let got = (&mut self.r).take(len).read_to_end(buf)?;
        if got as u64 != len {
            return Ok(Step::Truncated { offset, detail: "file shrank while being read".into() });
        }
        self.pos += 9 + len;
        if op == op::FOOTER {
            let left = self.len - self.pos;
            if left < 8 {
                return Ok(Step::Truncated { offset: self.pos, detail: "ends inside the closing magic".into() });
            }
            let mut m = [0u8; 8];
            self.r.read_exact(&mut m)?;
            self.pos += 8;
            if &m != MAGIC {
                return Ok(Step::Truncated {
                    offset: self.pos - 8,
                    detail: "footer is not followed by the closing magic".into(),
                });
            }
            return Ok(Step::End);
        }
        Ok(Step::Record { offset, op })
    }

    /// Reads `[start, end)` of the file (for the summary section), leaving the scan
    /// position where it was.
    pub(crate) fn read_range(&mut self, start: u64, end: u64) -> std::io::Result<Vec<u8>> {
        let here = self.pos;
        let f = self.r.get_mut();
        f.seek(SeekFrom::Start(start))?;
        let mut v = Vec::new();
        f.take(end - start).read_to_end(&mut v)?;
        self.r.seek(SeekFrom::Start(here))?;
        Ok(v)
    }
}

fn read_up_to(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..])? {
            0 => break,
            k => n += k,
        }
    }
    Ok(n)
}

/// Reads the footer at the end of the file, if there is a well-formed one:
/// `(summary_start, footer_offset)`.
pub(crate) fn read_footer(path: &std::path::Path) -> std::io::Result<Option<(u64, u64)>> {
    let mut f = File::open(path)?;
    let len = f.metadata()?.len();
    // Footer record: opcode + length (9) + 20 bytes, then the magic.
    const TAIL: u64 = 9 + 20 + 8;
    if len < 8 + TAIL {
        return Ok(None);
    }
    f.seek(SeekFrom::Start(len - TAIL))?;
    let mut t = [0u8; TAIL as usize];
    f.read_exact(&mut t)?;
    if &t[29..] != MAGIC || t[0] != op::FOOTER || t[1..9] != 20u64.to_le_bytes() {
        return Ok(None);
    }
    let mut a = [0u8; 8];
    a.copy_from_slice(&t[9..17]);
    let summary_start = u64::from_le_bytes(a);
    let footer_offset = len - TAIL;
    if summary_start >= footer_offset {
        return Ok(Some((0, footer_offset)));
    }
    Ok(Some((summary_start, footer_offset)))
}
