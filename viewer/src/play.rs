//! Playing MCAP files live over the Foxglove WebSocket protocol.

use crate::ViewerError;
use foxglove::{Context, PartialMetadata, RawChannel, Schema, WebSocketServerHandle};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Where and how fast [`play`] serves.
#[derive(Debug, Clone)]
pub struct PlayerOptions {
    /// 127.0.0.1 unless told otherwise: a viewer on this machine, nobody else.
    pub host: String,
    /// 8765 is Foxglove's default; 0 picks a free port (tests).
    pub port: u16,
    /// 1.0 plays at the capture's rate.
    pub speed: f64,
    /// Times to play the files through; `None` repeats until the process is stopped.
    pub loops: Option<u32>,
}

impl Default for PlayerOptions {
    fn default() -> Self {
        PlayerOptions {
            host: "127.0.0.1".into(),
            port: 8765,
            speed: 1.0,
            loops: None,
        }
    }
}

/// One message to send: its channel (index into the player's channels), time and bytes.
struct Queued {
    channel: usize,
    log_time: u64,
    data: Vec<u8>,
}

/// The messages of some MCAP files, merged by log time, behind a running server.
pub struct Player {
    /// Owns the channels: dropped, it closes them.
    _context: Arc<Context>,
    server: WebSocketServerHandle,
    channels: Vec<Arc<RawChannel>>,
    messages: Vec<Queued>,
    /// Topics of a later file that an earlier one already had (the first file's are played).
    pub shadowed: Vec<String>,
    address: String,
}

/// Read `files` (a sequence and any predictions files of it) and start serving them; the
/// messages go out once [`Player::run`] is called.
pub fn play(files: &[PathBuf], opts: &PlayerOptions) -> Result<Player, ViewerError> {
    let ctx = Context::new();
    let mut channels: Vec<Arc<RawChannel>> = Vec::new();
    let mut topics: Vec<String> = Vec::new();
    let mut shadowed = Vec::new();
    let mut messages = Vec::new();
    for path in files {
        read_file(
            path,
            &ctx,
            &mut channels,
            &mut topics,
            &mut shadowed,
            &mut messages,
        )?;
    }
    if messages.is_empty() {
        return Err(ViewerError::Mcap {
            path: files.first().cloned().unwrap_or_default(),
            message: "no messages to play".into(),
        });
    }
    // stable: messages of one time keep their files' order
    messages.sort_by_key(|m| m.log_time);
    let server = ctx
        .websocket_server()
        .bind(opts.host.clone(), opts.port)
        .name("you2me-bench")
        .start_blocking()
        .map_err(|e| ViewerError::Server(format!("{}:{}: {e}", opts.host, opts.port)))?;
    let address = format!("ws://{}:{}", opts.host, server.port());
    Ok(Player {
        _context: ctx,
        server,
        channels,
        messages,
        shadowed,
        address,
    })
}

fn read_file(
    path: &Path,
    ctx: &Arc<Context>,
    channels: &mut Vec<Arc<RawChannel>>,
    topics: &mut Vec<String>,
    shadowed: &mut Vec<String>,
    messages: &mut Vec<Queued>,
) -> Result<(), ViewerError> {
    let bytes = std::fs::read(path).map_err(|e| ViewerError::Io {
        path: path.to_path_buf(),
        source: e,
    })?;
    let first_of_file = topics.len();
    // (channel id in the file) -> index into `channels`, or None for a shadowed topic
    let mut ids: std::collections::BTreeMap<u16, Option<usize>> = Default::default();
    let stream = mcap::MessageStream::new(&bytes).map_err(|e| ViewerError::mcap(path, e))?;
    for m in stream {
        let m = m.map_err(|e| ViewerError::mcap(path, e))?;
        let slot = match ids.get(&m.channel.id) {
            Some(s) => *s,
            None => {
                let topic = m.channel.topic.clone();
                let s = if topics[..first_of_file].contains(&topic) {
                    shadowed.push(topic);
                    None
                } else {
                    let mut b = ctx
                        .channel_builder(topic.clone())
                        .message_encoding(m.channel.message_encoding.clone());
                    if let Some(s) = &m.channel.schema {
                        b = b.schema(Schema::new(
                            s.name.clone(),
                            s.encoding.clone(),
                            s.data.to_vec(),
                        ));
                    }
                    let raw = b
                        .build_raw()
                        .map_err(|e| ViewerError::mcap(path, format!("{topic}: {e}")))?;
                    channels.push(raw);
                    topics.push(topic);
                    Some(channels.len() - 1)
                };
                ids.insert(m.channel.id, s);
                s
            }
        };
        if let Some(channel) = slot {
            messages.push(Queued {
                channel,
                log_time: m.log_time,
                data: m.data.into_owned(),
            });
        }
    }
    Ok(())
}

impl Player {
    /// The address a viewer connects to (`ws://HOST:PORT`).
    pub fn address(&self) -> &str {
        &self.address
    }

    /// Send the messages at their recorded pace (divided by `speed`), `loops` times or for
    /// ever, then stop the server.
    pub fn run(self, opts: &PlayerOptions) {
        let speed = if opts.speed > 0.0 { opts.speed } else { 1.0 };
        let start = self.messages.first().map_or(0, |m| m.log_time);
        let mut round = 0u32;
        while opts.loops.is_none_or(|n| round < n) {
            let t0 = Instant::now();
            for m in &self.messages {
                let due = Duration::from_secs_f64((m.log_time - start) as f64 * 1e-9 / speed);
                if let Some(wait) = due.checked_sub(t0.elapsed()) {
                    std::thread::sleep(wait);
                }
                self.channels[m.channel]
                    .log_with_meta(&m.data, PartialMetadata::with_log_time(m.log_time));
            }
            round += 1;
        }
        self.server.stop().wait_blocking();
    }
}
