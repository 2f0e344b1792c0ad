//! [`FrameMcap`]: the file mechanics every MCAP this project writes shares (a temporary file,
//! zstd chunks, profile `you2me`, messages stamped with their frame's time, a metadata record,
//! the rename into place), so a writer only says which channels and messages it has.

use super::*;

/// An MCAP file written frame by frame to a temporary name and renamed to its target by
/// [`finish`](Self::finish); dropped unfinished, it leaves nothing behind.
pub struct FrameMcap {
    writer: Option<mcap::Writer<BufWriter<File>>>,
    tmp: PathBuf,
    target: PathBuf,
    fps: f64,
    sequence: u32,
}

impl FrameMcap {
    /// Start `target` (creating its folder) for frames at `fps`.
    pub fn create(target: &Path, fps: f64) -> Result<FrameMcap> {
        if let Some(parent) = target.parent() {
            std::fs::create_dir_all(parent).map_err(|e| CoreError::io(parent, e))?;
        }
        let tmp = crate::atomic::temp_path(target);
        let file = File::create(&tmp).map_err(|e| CoreError::io(&tmp, e))?;
        let writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("you2me")
            .create(BufWriter::new(file))
            .map_err(|e| mcap_err(&tmp, e))?;
        Ok(FrameMcap {
            writer: Some(writer),
            tmp,
            target: target.to_path_buf(),
            fps,
            sequence: 0,
        })
    }

    /// The file being written (the temporary name): what an error names.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    fn writer(&mut self) -> Result<&mut mcap::Writer<BufWriter<File>>> {
        let tmp = &self.tmp;
        self.writer
            .as_mut()
            .ok_or_else(|| CoreError::format(tmp, "writer already finished"))
    }

    /// A schema (`name`, `encoding`, `data`) and a channel `topic` using it.
    pub fn add_channel(
        &mut self,
        schema: (&str, &str, &[u8]),
        topic: &str,
        message_encoding: &str,
    ) -> Result<u16> {
        let tmp = self.tmp.clone();
        let w = self.writer()?;
        let id = w
            .add_schema(schema.0, schema.1, schema.2)
            .map_err(|e| mcap_err(&tmp, e))?;
        w.add_channel(id, topic, message_encoding, &BTreeMap::new())
            .map_err(|e| mcap_err(&tmp, e))
    }

    /// A channel `topic` on a schema already added (`schema` from [`add_schema`](Self::add_schema)).
    pub fn add_channel_on(
        &mut self,
        schema: u16,
        topic: &str,
        message_encoding: &str,
    ) -> Result<u16> {
        let tmp = self.tmp.clone();
        self.writer()?
            .add_channel(schema, topic, message_encoding, &BTreeMap::new())
            .map_err(|e| mcap_err(&tmp, e))
    }

    /// A schema alone, for several channels.
    pub fn add_schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> Result<u16> {
        let tmp = self.tmp.clone();
        self.writer()?
            .add_schema(name, encoding, data)
            .map_err(|e| mcap_err(&tmp, e))
    }

    /// One message of frame `frame` (1-based): log and publish time are the frame's time.
    pub fn put(&mut self, channel: u16, frame: u32, data: &[u8]) -> Result<()> {
        let t = frame_time_ns(frame, self.fps);
        self.sequence += 1;
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: t,
            publish_time: t,
        };
        let tmp = self.tmp.clone();
        self.writer()?
            .write_to_known_channel(&header, data)
            .map_err(|e| mcap_err(&tmp, e))
    }

    /// Write the metadata record `name` and the summary, sync, and rename into place.
    pub fn finish(mut self, name: &str, metadata: BTreeMap<String, String>) -> Result<()> {
        let tmp = self.tmp.clone();
        let mut w = self
            .writer
            .take()
            .ok_or_else(|| CoreError::format(&tmp, "writer already finished"))?;
        w.write_metadata(&mcap::records::Metadata {
            name: name.into(),
            metadata,
        })
        .map_err(|e| mcap_err(&tmp, e))?;
        w.finish().map_err(|e| mcap_err(&tmp, e))?;
        let file = w
            .into_inner()
            .into_inner()
            .map_err(|e| CoreError::io(&tmp, e.into_error()))?;
        file.sync_all().map_err(|e| CoreError::io(&tmp, e))?;
        drop(file);
        crate::atomic::commit(&tmp, &self.target)
    }
}

impl Drop for FrameMcap {
    fn drop(&mut self) {
        if self.writer.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}
