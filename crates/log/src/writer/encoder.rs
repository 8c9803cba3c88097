//! The encoder: records to MCAP messages (protobuf) on the five topics, chunks, scene
//! updates, independent of threads and files (tests drive it over a buffer).

use super::*;

/// The MCAP writing, independent of threads and files (tests drive it over a buffer).
pub(crate) struct Core<W: Write + Seek> {
    mcap: mcap::Writer<W>,
    path: PathBuf,
    channels: [u16; 5],
    seq: [u32; 5],
    start_ns: u64,
    buf: Vec<u8>,
    state_pb: StatePb,
    scene: SceneOptions,
    next_scene_t: f64,
    node_name: String,
    drops_shared: Arc<AtomicU64>,
    stats: WriterStats,
}

pub(crate) const STATE: usize = 0;
pub(crate) const MODE: usize = 1;
pub(crate) const TIMING: usize = 2;
pub(crate) const SCENE: usize = 3;
pub(crate) const LOG: usize = 4;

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
            .compression_level(ZSTD_LEVEL)
            .library(concat!("pendubot-log ", env!("CARGO_PKG_VERSION")))
            .create(w)
            .map_err(werr)?;
        let mut channels = [0u16; 5];
        for (slot, topic) in channels.iter_mut().zip(TOPICS) {
            let (schema_encoding, schema, message_encoding) = schema::channel_schema(topic);
            let sid = mcap
                .add_schema(schema::schema_name(topic), schema_encoding, &schema)
                .map_err(werr)?;
            *slot = mcap
                .add_channel(sid, topic, message_encoding, &Default::default())
                .map_err(werr)?;
        }
        let start_ns = unix_ns(opts.start_time);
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
            mcap,
            path: path.to_path_buf(),
            channels,
            seq: [0; 5],
            start_ns,
            buf: Vec::with_capacity(4096),
            state_pb: StatePb::default(),
            scene: opts.scene,
            next_scene_t: f64::NEG_INFINITY,
            node_name: opts.node_name.clone(),
            drops_shared,
            stats: WriterStats::default(),
        })
    }

    pub(crate) fn log_time(&self, t: f64) -> u64 {
        // NaN and negative times are clamped to the start.
        let ns = (t.max(0.0) * 1e9).round();
        self.start_ns.saturating_add(if ns >= u64::MAX as f64 {
            u64::MAX
        } else {
            ns as u64
        })
    }

    pub(crate) fn emit(&mut self, idx: usize, log_time: u64) -> Result<(), WriterError> {
        let header = mcap::records::MessageHeader {
            channel_id: self.channels[idx],
            // State messages carry no sequence number (0, "not used" in MCAP): `t` orders
            // and dates them, and a counter that changes in every message costs ~3 bytes each.
            sequence: if idx == STATE { 0 } else { self.seq[idx] },
            log_time,
            publish_time: log_time,
        };
        self.seq[idx] = self.seq[idx].wrapping_add(1);
        self.mcap
            .write_to_known_channel(&header, &self.buf)
            .map_err(|source| WriterError::Write {
                path: self.path.clone(),
                source,
            })?;
        match idx {
            STATE => self.stats.state += 1,
            MODE => self.stats.mode += 1,
            TIMING => self.stats.timing += 1,
            SCENE => self.stats.scene += 1,
            _ => self.stats.log += 1,
        }
        Ok(())
    }

    pub(crate) fn encode(&mut self, idx: usize, value: &impl Message) -> Result<(), WriterError> {
        self.buf.clear();
        value
            .encode(&mut self.buf)
            .map_err(|source| WriterError::Encode {
                topic: TOPICS[idx],
                source,
            })
    }

    pub(crate) fn log_line(
        &mut self,
        log_time: u64,
        level: Level,
        message: &str,
    ) -> Result<(), WriterError> {
        let v = schema::log_message(log_time, level.foxglove(), message, &self.node_name);
        self.encode(LOG, &v)?;
        self.emit(LOG, log_time)
    }

    pub(crate) fn write(&mut self, env: &Envelope) -> Result<(), WriterError> {
        let t = env.record.t();
        let log_time = self.log_time(t);
        if env.dropped_before > 0 {
            self.stats.drops_seen += env.dropped_before;
            let msg = format!("{} samples dropped", env.dropped_before);
            self.log_line(log_time, Level::Warn, &msg)?;
        }
        match &env.record {
            Record::State(s) => {
                let mut pb = std::mem::take(&mut self.state_pb);
                pb.fill(s);
                let r = self.encode(STATE, &pb);
                self.state_pb = pb;
                r?;
                self.emit(STATE, log_time)?;
                if self.scene.rate_hz > 0.0 && t >= self.next_scene_t {
                    self.next_scene_t = t + 1.0 / self.scene.rate_hz;
                    let v = schema::scene_update(
                        log_time,
                        self.scene.link1_m,
                        self.scene.link2_m,
                        s.x_hat[0],
                        s.x_hat[2],
                    );
                    self.encode(SCENE, &v)?;
                    self.emit(SCENE, log_time)?;
                }
            }
            Record::Mode(m) => {
                self.encode(MODE, &ModeChangePb::from_record(m))?;
                self.emit(MODE, log_time)?;
            }
            Record::Timing(ts) => {
                let mut ts = *ts;
                ts.drops = ts.drops.max(self.drops_shared.load(Ordering::Relaxed));
                self.encode(TIMING, &TimingPb::from_record(&ts))?;
                self.emit(TIMING, log_time)?;
            }
            Record::Log(l) => {
                let msg = if l.value.is_nan() {
                    l.message.to_string()
                } else {
                    format!("{} {}", l.message, l.value)
                };
                self.log_line(log_time, l.level, &msg)?;
            }
        }
        Ok(())
    }

    /// Closes the current chunk and flushes the underlying writer.
    pub(crate) fn flush(&mut self) -> Result<(), WriterError> {
        self.mcap.flush().map_err(|source| WriterError::Write {
            path: self.path.clone(),
            source,
        })?;
        self.stats.flushes += 1;
        Ok(())
    }

    pub(crate) fn stats(&self) -> WriterStats {
        self.stats
    }

    /// Writes the summary and footer and returns the underlying writer.
    pub(crate) fn finish(mut self) -> Result<(W, WriterStats), WriterError> {
        self.mcap.finish().map_err(|source| WriterError::Write {
            path: self.path.clone(),
            source,
        })?;
        Ok((self.mcap.into_inner(), self.stats))
    }
}
