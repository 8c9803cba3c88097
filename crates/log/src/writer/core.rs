//! The MCAP side of the writer: a file's header, schemas, channels, configuration and
//! metadata, and the messages of [`crate::encode::Encoder`] written to their channels with
//! their sequence numbers and counts; independent of threads and files (tests drive it over a
//! buffer).

use super::*;
use crate::encode::{EncodeError, Encoder, Out};
use crate::schema::Topic;

/// The file's channels: where the encoder's messages are written.
pub(crate) struct McapOut<W: Write + Seek> {
    mcap: mcap::Writer<W>,
    path: PathBuf,
    channels: [u16; Topic::ALL.len()],
    seq: [u32; Topic::ALL.len()],
    stats: WriterStats,
}

impl<W: Write + Seek> Out for McapOut<W> {
    type Error = WriterError;

    fn put(&mut self, topic: Topic, log_time: u64, data: &[u8]) -> Result<(), WriterError> {
        let i = topic.index();
        let header = mcap::records::MessageHeader {
            channel_id: self.channels[i],
            // State messages carry no sequence number (0, "not used" in MCAP): `t` orders
            // and dates them, and a counter that changes in every message costs ~3 bytes each.
            sequence: if topic == Topic::State {
                0
            } else {
                self.seq[i]
            },
            log_time,
            publish_time: log_time,
        };
        self.seq[i] = self.seq[i].wrapping_add(1);
        self.mcap
            .write_to_known_channel(&header, data)
            .map_err(|source| WriterError::Write {
                path: self.path.clone(),
                source,
            })?;
        match topic {
            Topic::State => self.stats.state += 1,
            Topic::Mode => self.stats.mode += 1,
            Topic::Timing => self.stats.timing += 1,
            Topic::Scene => self.stats.scene += 1,
            Topic::Log => self.stats.log += 1,
            Topic::Event => self.stats.event += 1,
        }
        Ok(())
    }
}

impl From<EncodeError<WriterError>> for WriterError {
    fn from(e: EncodeError<WriterError>) -> WriterError {
        match e {
            EncodeError::Encode(topic, source) => WriterError::Encode {
                topic: topic.name(),
                source,
            },
            EncodeError::Out(e) => e,
        }
    }
}

/// One MCAP file of a log: its channels and the encoder.
pub(crate) struct Core<W: Write + Seek> {
    out: McapOut<W>,
    enc: Encoder,
    drops_shared: Arc<AtomicU64>,
    /// `t` of the first and the last state sample written, s.
    state_t: Option<(f64, f64)>,
}

impl<W: Write + Seek> Core<W> {
    #[cfg(test)]
    pub(crate) fn new(
        w: W,
        path: &Path,
        opts: &WriterOptions,
        drops_shared: Arc<AtomicU64>,
    ) -> Result<Self, WriterError> {
        Self::new_part(w, path, opts, drops_shared, 1)
    }

    /// The head of the `part`-th file of a log (the metadata record says which part).
    pub(crate) fn new_part(
        w: W,
        path: &Path,
        opts: &WriterOptions,
        drops_shared: Arc<AtomicU64>,
        part: u32,
    ) -> Result<Self, WriterError> {
        let werr = |source| WriterError::Write {
            path: path.to_path_buf(),
            source,
        };
        let compression = match opts.compression {
            Compression::Zstd => Some(mcap::Compression::Zstd),
            Compression::None => None,
        };
        let mut mcap = mcap::WriteOptions::new()
            .compression(compression)
            .chunk_size(Some(opts.chunk_size.max(1024)))
            .compression_threads(0)
            .compression_level(opts.zstd_level)
            // No message or chunk indexes: 16 bytes a message, more than a third of the file
            // (docs/performance.md, "Where the bytes go"). Readers read the chunks in order
            // (ours, Foxglove's unindexed path: a file of at most log.rotate_mb); the summary
            // keeps the statistics, schemas, channels and the attachment and metadata indexes.
            .emit_message_indexes(false)
            .emit_chunk_indexes(false)
            .library(concat!("pendubot-log ", env!("CARGO_PKG_VERSION")))
            .create(w)
            .map_err(werr)?;
        let mut channels = [0u16; Topic::ALL.len()];
        for (slot, topic) in channels.iter_mut().zip(Topic::ALL) {
            let (schema_encoding, schema, message_encoding) = topic.channel_schema();
            let sid = mcap
                .add_schema(topic.schema_name(), schema_encoding, &schema)
                .map_err(werr)?;
            let mut meta = std::collections::BTreeMap::new();
            if topic == Topic::State {
                let (k, v) = crate::proto::T_FROM_LOG_TIME;
                meta.insert(k.to_string(), v.to_string());
            }
            *slot = mcap
                .add_channel(sid, topic.name(), message_encoding, &meta)
                .map_err(werr)?;
        }
        let enc = Encoder::new(opts.start_time, opts.scene, &opts.node_name);
        let start_ns = enc.start_ns();
        mcap.attach(&mcap::Attachment {
            log_time: start_ns,
            create_time: start_ns,
            name: schema::CONFIG_ATTACHMENT.to_string(),
            media_type: "application/toml".to_string(),
            data: std::borrow::Cow::Borrowed(opts.config_toml.as_bytes()),
        })
        .map_err(werr)?;
        let mut meta = std::collections::BTreeMap::new();
        meta.insert("start_unix_ns".to_string(), start_ns.to_string());
        meta.insert("part".to_string(), part.to_string());
        meta.insert(
            "writer".to_string(),
            concat!("pendubot-log ", env!("CARGO_PKG_VERSION")).to_string(),
        );
        mcap.write_metadata(&mcap::records::Metadata {
            name: schema::RUN_METADATA.to_string(),
            metadata: meta,
        })
        .map_err(werr)?;
        mcap.flush().map_err(werr)?;
        Ok(Self {
            out: McapOut {
                mcap,
                path: path.to_path_buf(),
                channels,
                seq: [0; Topic::ALL.len()],
                stats: WriterStats::default(),
            },
            enc,
            drops_shared,
            state_t: None,
        })
    }

    /// The log time of sample time `t` ([`Encoder::log_time`]).
    pub(crate) fn log_time(&self, t: f64) -> u64 {
        self.enc.log_time(t)
    }

    /// A `/log` line at `log_time`.
    pub(crate) fn log_line(
        &mut self,
        log_time: u64,
        level: Level,
        message: &str,
    ) -> Result<(), WriterError> {
        Ok(self.enc.log_line(&mut self.out, log_time, level, message)?)
    }

    /// Writes a record: a warning first if records were dropped before it, a timing snapshot
    /// with its `drops` raised to the sink's shared count.
    pub(crate) fn write(&mut self, env: &Envelope) -> Result<(), WriterError> {
        if env.dropped_before > 0 {
            self.out.stats.drops_seen += env.dropped_before;
            let msg = format!("{} samples dropped", env.dropped_before);
            self.log_line(self.log_time(env.record.t()), Level::Warn, &msg)?;
        }
        let mut record = env.record;
        match &mut record {
            Record::Timing(ts) => {
                ts.drops = ts.drops.max(self.drops_shared.load(Ordering::Relaxed));
            }
            Record::State(s) => {
                // As a reader gets them back (the log time).
                let t = crate::proto::stored_t(s.t);
                let first = self.state_t.map_or(t, |(f, _)| f);
                self.state_t = Some((first, t));
            }
            _ => {}
        }
        Ok(self.enc.record(&record, &mut self.out)?)
    }

    /// Closes the current chunk and flushes the underlying writer.
    pub(crate) fn flush(&mut self) -> Result<(), WriterError> {
        self.out.mcap.flush().map_err(|source| WriterError::Write {
            path: self.out.path.clone(),
            source,
        })?;
        self.out.stats.flushes += 1;
        Ok(())
    }

    pub(crate) fn stats(&self) -> WriterStats {
        self.out.stats
    }

    /// Writes the file's [`schema::PART_METADATA`], the summary and the footer, and returns the
    /// underlying writer.
    pub(crate) fn finish(self) -> Result<(W, WriterStats), WriterError> {
        let mut out = self.out;
        let werr = |source| WriterError::Write {
            path: out.path.clone(),
            source,
        };
        let mut meta = std::collections::BTreeMap::new();
        meta.insert("states".to_string(), out.stats.state.to_string());
        if let Some((first, last)) = self.state_t {
            // `{:?}` of an f64 reads back exactly.
            meta.insert("first_t".to_string(), format!("{first:?}"));
            meta.insert("last_t".to_string(), format!("{last:?}"));
        }
        let part = mcap::records::Metadata {
            name: schema::PART_METADATA.to_string(),
            metadata: meta,
        };
        out.mcap.write_metadata(&part).map_err(werr)?;
        out.mcap.finish().map_err(werr)?;
        Ok((out.mcap.into_inner(), out.stats))
    }
}
