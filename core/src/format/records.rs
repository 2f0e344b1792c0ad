//! The record layer: walking an MCAP file's records and chunks with every length checked, the
//! metadata record, and the guard that turns a parser panic into an error naming the file.

use super::*;

/// Read the metadata record only.
pub fn read_meta(path: &Path) -> Result<SequenceMeta> {
    guarded(path, || meta_of_file(path))
}

/// The `json` entry of a `you2me.sequence` Metadata record body (None for another name),
/// parsed by hand with every length bounds-checked (the `mcap` crate's summary parser
/// allocates whatever a corrupt string length claims).
pub(crate) fn metadata_json(path: &Path, at: u64, rec: &[u8]) -> Result<Option<String>> {
    let bad = |m: String| CoreError::Mcap {
        path: path.to_path_buf(),
        message: m,
    };
    struct Cursor<'a> {
        b: &'a [u8],
        i: usize,
    }
    impl<'a> Cursor<'a> {
        fn u32(&mut self) -> Option<u32> {
            let v = self.b.get(self.i..self.i + 4)?;
            self.i += 4;
            Some(u32::from_le_bytes(v.try_into().ok()?))
        }
        fn bytes(&mut self, n: usize) -> Option<&'a [u8]> {
            let v = self.b.get(self.i..self.i.checked_add(n)?)?;
            self.i += n;
            Some(v)
        }
        fn string(&mut self) -> Option<&'a str> {
            let n = self.u32()? as usize;
            std::str::from_utf8(self.bytes(n)?).ok()
        }
    }
    let mut c = Cursor { b: rec, i: 0 };
    let err = || bad(format!("corrupt metadata record at byte {at}"));
    let name = c.string().ok_or_else(err)?;
    if name != METADATA_NAME {
        return Ok(None);
    }
    let map_len = c.u32().ok_or_else(err)? as usize;
    let map = c.bytes(map_len).ok_or_else(err)?;
    let mut m = Cursor { b: map, i: 0 };
    while m.i < map.len() {
        let k = m.string().ok_or_else(err)?;
        let v = m.string().ok_or_else(err)?;
        if k == "json" {
            return Ok(Some(v.to_string()));
        }
    }
    Err(CoreError::format(
        path,
        "sequence metadata has no `json` entry",
    ))
}

/// The sequence metadata, found by walking the top-level records and reading only the
/// Metadata ones (every other record is skipped with a seek).
pub(crate) fn meta_of_file(path: &Path) -> Result<SequenceMeta> {
    let mut json = None;
    walk_records(
        path,
        u64::MAX,
        |op| op == 0x0C,
        |at, _op, body| {
            json = metadata_json(path, at, body)?;
            Ok(json.is_none())
        },
    )?;
    let json = json.ok_or_else(|| {
        CoreError::format(
            path,
            format!("no `{METADATA_NAME}` metadata record: not written by you2me-bench ingest"),
        )
    })?;
    serde_json::from_str(&json).map_err(|e| CoreError::Json {
        path: path.to_path_buf(),
        source: e,
    })
}

/// Walk the top-level records of an MCAP file from disk, one record in memory at a time:
/// `want(op)` says which record bodies to read (the others are skipped with a seek) and
/// `f(byte offset, op, body)` returns whether to go on. Stops after the footer. Every length
/// is checked against the file size, and no body larger than [`MAX_CHUNK_BYTES`] is read.
pub(crate) fn walk_records(
    path: &Path,
    max_file_bytes: u64,
    mut want: impl FnMut(u8) -> bool,
    mut f: impl FnMut(u64, u8, &[u8]) -> Result<bool>,
) -> Result<()> {
    use std::io::{Read, Seek, SeekFrom};
    let io = |e| CoreError::io(path, e);
    let bad = |m: String| CoreError::Mcap {
        path: path.to_path_buf(),
        message: m,
    };
    let file = File::open(path).map_err(io)?;
    let size = file.metadata().map_err(io)?.len();
    if size > max_file_bytes {
        return Err(bad(format!(
            "{size} bytes: larger than the limit of {max_file_bytes}"
        )));
    }
    let mut r = std::io::BufReader::with_capacity(1 << 16, file);
    const MAGIC: u64 = 8;
    if size < MAGIC {
        return Err(bad("shorter than the MCAP magic".into()));
    }
    r.seek(SeekFrom::Start(MAGIC)).map_err(io)?;
    let mut at = MAGIC;
    let mut body = Vec::new();
    while at + 9 <= size {
        let mut head = [0u8; 9];
        r.read_exact(&mut head).map_err(io)?;
        let op = head[0];
        let len = u64::from_le_bytes(head[1..9].try_into().unwrap_or([0; 8]));
        if len > size - at - 9 {
            return Err(bad(format!(
                "record at byte {at} runs past the end of the file"
            )));
        }
        if want(op) {
            if len > MAX_CHUNK_BYTES {
                return Err(bad(format!(
                    "record at byte {at} claims {len} bytes (limit {MAX_CHUNK_BYTES})"
                )));
            }
            body.resize(len as usize, 0);
            r.read_exact(&mut body).map_err(io)?;
            if !f(at, op, &body)? {
                return Ok(());
            }
        } else {
            r.seek_relative(len as i64).map_err(io)?;
        }
        if op == 0x02 {
            break; // footer
        }
        at += 9 + len;
    }
    Ok(())
}

/// What [`stream_messages`] calls per message: (topic, schema name, log time, data) -> go on?
pub(crate) type MessageVisitor<'a> = dyn FnMut(&str, &str, u64, &[u8]) -> Result<bool> + 'a;

/// Call `f(topic, schema name, log time ns, payload)` for every message of an MCAP file in
/// file order, reading one chunk at a time (memory does not grow with the file), with each
/// record's length-prefixed fields checked before the `mcap` crate parses it. `f` sees the
/// messages on the topics `keep` accepts (the others are not copied) and returns whether to
/// go on.
pub(crate) fn stream_messages(
    path: &Path,
    max_file_bytes: u64,
    keep: &dyn Fn(&str) -> bool,
    f: &mut MessageVisitor<'_>,
) -> Result<()> {
    let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
    // channel id -> (topic, schema id)
    let mut channels: BTreeMap<u16, (String, u16)> = BTreeMap::new();
    let mut on_record = |at: u64, op: u8, body: &[u8]| -> Result<bool> {
        check_fields(path, at as usize, op, body)?;
        match op {
            0x03..=0x05 => {}
            _ => return Ok(true),
        }
        match mcap::parse_record(op, body).map_err(|e| mcap_err(path, e))? {
            mcap::records::Record::Schema { header, .. } => {
                schemas.insert(header.id, header.name);
            }
            mcap::records::Record::Channel(c) => {
                channels.insert(c.id, (c.topic, c.schema_id));
            }
            mcap::records::Record::Message { header, data } => {
                let (topic, schema_id) =
                    channels
                        .get(&header.channel_id)
                        .ok_or_else(|| CoreError::Mcap {
                            path: path.to_path_buf(),
                            message: format!(
                                "message at byte {at} on unknown channel {}",
                                header.channel_id
                            ),
                        })?;
                if keep(topic) {
                    let schema = schemas.get(schema_id).map(String::as_str).unwrap_or("");
                    return f(topic, schema, header.log_time, &data);
                }
            }
            _ => {}
        }
        Ok(true)
    };
    let mut go_on = true;
    // Besides schemas, channels, messages and chunks, the small records whose strings and maps
    // a corrupt file could overrun (indexes, statistics, metadata) are read and checked, so a
    // damaged file is refused as a whole as before; message indexes and attachments are skipped.
    let read = |op: u8| {
        matches!(
            op,
            0x03 | 0x04 | 0x05 | 0x06 | 0x08 | 0x0A | 0x0B | 0x0C | 0x0D
        )
    };
    walk_records(path, max_file_bytes, read, |at, op, body| {
        if op == 0x06 {
            let data = chunk_records(path, at as usize, body)?;
            let mut i = 0usize;
            while i < data.len() && go_on {
                let inner_op = data[i];
                let len =
                    u64::from_le_bytes(data[i + 1..i + 9].try_into().unwrap_or([0; 8])) as usize;
                go_on = on_record(at, inner_op, &data[i + 9..i + 9 + len])?;
                i += 9 + len;
            }
        } else {
            go_on = on_record(at, op, body)?;
        }
        Ok(go_on)
    })
}

/// Largest uncompressed chunk accepted (ingest writes chunks of about 1 MB).
pub const MAX_CHUNK_BYTES: u64 = 256 << 20;

thread_local! {
    static GUARDED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// True while a `guarded` parse runs on this thread: a panic hook can stay silent, since the
/// panic becomes an ordinary error.
pub fn in_guarded_parse() -> bool {
    GUARDED.with(|g| g.get())
}

/// Run a parse of untrusted bytes through the `mcap` crate, turning a panic inside it (the
/// fuzzer found `capacity overflow` on corrupt chunks) into an error naming the file.
pub(crate) fn guarded<T>(path: &Path, f: impl FnOnce() -> Result<T>) -> Result<T> {
    let was = GUARDED.with(|g| g.replace(true));
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    GUARDED.with(|g| g.set(was));
    r.unwrap_or_else(|_| {
        Err(CoreError::Mcap {
            path: path.to_path_buf(),
            message: "corrupt records (reader panicked)".into(),
        })
    })
}

/// The metadata's frame count, refused when the file is too small to hold that many frames
/// (each frame's messages take at least a byte even compressed), so that a corrupt count
/// cannot make the reader allocate per-frame slots for billions of frames.
pub(crate) fn frames_within_file(path: &Path, meta: &SequenceMeta) -> Result<usize> {
    let size = std::fs::metadata(path)
        .map_err(|e| CoreError::io(path, e))?
        .len();
    if meta.frames as u64 > size {
        return Err(CoreError::format(
            path,
            format!(
                "metadata claims {} frames, more than a {size}-byte file can hold",
                meta.frames
            ),
        ));
    }
    Ok(meta.frames as usize)
}

/// Field layouts of the MCAP records that carry length-prefixed strings, maps or bytes.
#[derive(Clone, Copy)]
pub(crate) enum Field {
    Fixed(usize),
    /// u32 length + UTF-8 bytes
    Str,
    /// u32 length + bytes (maps of fixed-size entries, schema data)
    Bytes32,
    /// u32 byte length + (string, string) pairs
    StrMap,
}

/// Check that every length-prefixed field of a record fits inside the record, before the
/// `mcap` crate's parser allocates what the prefix claims (the fuzzer found 4 GB requests).
pub(crate) fn check_fields(path: &Path, at: usize, op: u8, body: &[u8]) -> Result<()> {
    use Field::*;
    let layout: &[Field] = match op {
        0x03 => &[Fixed(2), Str, Str, Bytes32], // Schema
        0x04 => &[Fixed(4), Str, Str, StrMap],  // Channel
        0x08 => &[Fixed(32), Bytes32, Fixed(8), Str, Fixed(16)], // ChunkIndex
        0x0A => &[Fixed(40), Str, Str],         // AttachmentIndex
        0x0B => &[Fixed(8 + 2 + 4 * 4 + 16), Bytes32], // Statistics
        0x0C => &[Str, StrMap],                 // Metadata
        0x0D => &[Fixed(16), Str],              // MetadataIndex
        _ => return Ok(()),
    };
    let bad = || CoreError::Mcap {
        path: path.to_path_buf(),
        message: format!("record {op:#04x} at byte {at}: a length runs past the record"),
    };
    let take_len = |i: &mut usize| -> Result<usize> {
        let b = body.get(*i..*i + 4).ok_or_else(bad)?;
        *i += 4;
        let n = u32::from_le_bytes(b.try_into().map_err(|_| bad())?) as usize;
        if n > body.len() - *i {
            return Err(bad());
        }
        Ok(n)
    };
    let mut i = 0usize;
    for f in layout {
        match *f {
            Fixed(n) => {
                if n > body.len() - i {
                    return Err(bad());
                }
                i += n;
            }
            Str | Bytes32 => i += take_len(&mut i)?,
            StrMap => {
                let n = take_len(&mut i)?;
                let end = i + n;
                while i < end {
                    for _ in 0..2 {
                        let k = take_len(&mut i)?;
                        if i + k > end {
                            return Err(bad());
                        }
                        i += k;
                    }
                }
            }
        }
    }
    Ok(())
}

/// The records of a chunk, decompressed, after checking its declared sizes and that every
/// record inside fits in the decompressed data (the `mcap` reader allocates whatever an inner
/// record claims): every inner record's 9-byte header and body lie inside the returned bytes.
pub(crate) fn chunk_records<'a>(
    path: &Path,
    at: usize,
    body: &'a [u8],
) -> Result<std::borrow::Cow<'a, [u8]>> {
    let bad = |m: String| CoreError::Mcap {
        path: path.to_path_buf(),
        message: format!("chunk at byte {at}: {m}"),
    };
    let u64_at = |o: usize| {
        body.get(o..o + 8)
            .map(|b| u64::from_le_bytes(b.try_into().unwrap_or([0; 8])))
    };
    let uncompressed = u64_at(16).ok_or_else(|| bad("truncated header".into()))?;
    if uncompressed > MAX_CHUNK_BYTES {
        return Err(bad(format!(
            "claims {uncompressed} uncompressed bytes (limit {MAX_CHUNK_BYTES})"
        )));
    }
    let clen = body
        .get(28..32)
        .map(|b| u32::from_le_bytes(b.try_into().unwrap_or([0; 4])) as usize)
        .ok_or_else(|| bad("truncated header".into()))?;
    let comp_end = 32usize
        .checked_add(clen)
        .filter(|&e| e <= body.len())
        .ok_or_else(|| bad("bad compression name".into()))?;
    let compression =
        std::str::from_utf8(&body[32..comp_end]).map_err(|_| bad("bad compression name".into()))?;
    let rlen = u64_at(comp_end).ok_or_else(|| bad("truncated header".into()))?;
    let records = body
        .get(comp_end + 8..)
        .filter(|r| r.len() as u64 >= rlen)
        .ok_or_else(|| bad("records run past the chunk".into()))?;
    let records = &records[..rlen as usize];
    let data: std::borrow::Cow<'a, [u8]> = match compression {
        "" => std::borrow::Cow::Borrowed(records),
        "zstd" => std::borrow::Cow::Owned(
            zstd::bulk::decompress(records, uncompressed as usize)
                .map_err(|e| bad(format!("zstd: {e}")))?,
        ),
        other => return Err(bad(format!("unsupported chunk compression {other:?}"))),
    };
    if data.len() as u64 != uncompressed {
        return Err(bad(format!(
            "decompresses to {} bytes, header says {uncompressed}",
            data.len()
        )));
    }
    let mut i = 0usize;
    while i < data.len() {
        let len = data
            .get(i + 1..i + 9)
            .map(|b| u64::from_le_bytes(b.try_into().unwrap_or([0; 8])))
            .ok_or_else(|| bad("truncated inner record".into()))?;
        if len > (data.len() - i - 9) as u64 {
            return Err(bad(format!(
                "inner record at offset {i} claims {len} bytes"
            )));
        }
        i += 9 + len as usize;
    }
    Ok(data)
}

/// Largest outside MCAP file (e.g. a ROS 2 bag) read by [`for_each_mcap_message`].
pub const MAX_OUTSIDE_MCAP_BYTES: u64 = 16 << 30;

/// Call `f(topic, schema name, log time ns, payload)` for every message of an MCAP file from
/// outside (e.g. a ROS 2 bag in MCAP storage), in file order, with the same record checks and
/// panic guard as [`load_sequence`]. Chunks compressed with anything but zstd or nothing are
/// refused by the reader with an error naming the file.
pub fn for_each_mcap_message<E: From<CoreError>>(
    path: &Path,
    mut f: impl FnMut(&str, &str, u64, &[u8]) -> std::result::Result<(), E>,
) -> std::result::Result<(), E> {
    let mut caller = CallerError::new();
    let walked = guarded(path, || {
        stream_messages(
            path,
            MAX_OUTSIDE_MCAP_BYTES,
            &|_| true,
            &mut |topic, schema, log_ns, data| caller.keep(f(topic, schema, log_ns, data)),
        )
    });
    caller.finish(walked)
}

/// The caller's own error from inside a reader's callback: kept while the reader stops
/// cleanly (the callback returns "stop"), and returned after the reader's errors, unchanged.
pub(crate) struct CallerError<E>(Option<E>);

impl<E: From<CoreError>> CallerError<E> {
    pub(crate) fn new() -> Self {
        CallerError(None)
    }

    /// What a reader's callback returns: go on after `Ok`; keep the error and stop after `Err`.
    pub(crate) fn keep(&mut self, r: std::result::Result<(), E>) -> Result<bool> {
        match r {
            Ok(()) => Ok(true),
            Err(e) => {
                self.0 = Some(e);
                Ok(false)
            }
        }
    }

    pub(crate) fn failed(&self) -> bool {
        self.0.is_some()
    }

    /// The reader's error if it failed, else the caller's, if any.
    pub(crate) fn finish(self, walked: Result<()>) -> std::result::Result<(), E> {
        walked?;
        self.0.map_or(Ok(()), Err)
    }
}
