//! What `inspect` prints: the channels and metadata of a file.

use super::*;

/// One channel's line in an [`Inspection`].
#[derive(Debug, Clone, Serialize)]
pub struct ChannelSummary {
    pub topic: String,
    pub schema: String,
    pub message_encoding: String,
    pub messages: u64,
}

/// What `inspect` prints.
#[derive(Debug, Clone, Serialize)]
pub struct Inspection {
    pub file: String,
    pub bytes: u64,
    pub messages: u64,
    pub chunks: usize,
    pub compression: Vec<String>,
    pub start_ns: u64,
    pub end_ns: u64,
    pub channels: Vec<ChannelSummary>,
    pub meta: SequenceMeta,
}

/// Summarise an ingested MCAP file from its summary section.
pub fn inspect(path: &Path) -> Result<Inspection> {
    guarded(path, || inspect_unguarded(path))
}

pub(crate) fn inspect_unguarded(path: &Path) -> Result<Inspection> {
    let meta = meta_of_file(path)?;
    // the loader's record checks, before the `mcap` crate's summary parser sees the bytes
    stream_messages(path, u64::MAX, &|_| false, &mut |_, _, _, _| Ok(true))?;
    let buf = std::fs::read(path).map_err(|e| CoreError::io(path, e))?;
    let summary = mcap::Summary::read(&buf)
        .map_err(|e| mcap_err(path, e))?
        .ok_or_else(|| CoreError::format(path, "MCAP has no summary section"))?;
    let stats = summary
        .stats
        .clone()
        .ok_or_else(|| CoreError::format(path, "MCAP has no statistics record"))?;
    let mut channels: Vec<ChannelSummary> = summary
        .channels
        .values()
        .map(|c| ChannelSummary {
            topic: c.topic.clone(),
            schema: c
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default(),
            message_encoding: c.message_encoding.clone(),
            messages: stats
                .channel_message_counts
                .get(&c.id)
                .copied()
                .unwrap_or(0),
        })
        .collect();
    channels.sort_by(|a, b| a.topic.cmp(&b.topic));
    let mut compression: Vec<String> = summary
        .chunk_indexes
        .iter()
        .map(|c| c.compression.clone())
        .collect();
    compression.sort();
    compression.dedup();
    Ok(Inspection {
        file: path.display().to_string(),
        bytes: buf.len() as u64,
        messages: stats.message_count,
        chunks: summary.chunk_indexes.len(),
        compression,
        start_ns: stats.message_start_time,
        end_ns: stats.message_end_time,
        channels,
        meta,
    })
}
