//! MCAP recording of a run ([`Recorder`]) and reading a log back ([`read_log_info`]).
//!
//! The recorder subscribes to every recorded service of its node's namespace and, on each
//! step, writes what became consumable in that step, in a fixed order (the topic table
//! below, then by `header.step`, `stamp_ns`, `seq`). `log_time` is the bus time of the step,
//! `publish_time` the message stamp; nothing from the wall clock goes into the file, so two
//! lockstep runs with one seed give byte-identical logs. Chunks are closed every
//! `flush_every_steps` steps (and when they reach `chunk_size`) and written out at once, so a
//! file cut by `kill -9` is readable up to its last complete chunk.
//!
//! Heartbeats (wall-clock liveness) and `StepDone` handshakes are not recorded.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Read};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, SyncSender};
use std::thread::JoinHandle;

use mcap::records::MessageHeader;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};

use crate::error::BusError;
use crate::foxglove;
use crate::json::{JsonField, JsonMessage};
use crate::msg::*;
use crate::node::{BusNode, Step};
use crate::pubsub::{FlsSubscriber, Message, Subscriber};
use crate::services;

/// Recording and log-reading errors.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{path}: {error}")]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{path}: MCAP: {detail}")]
    Mcap { path: PathBuf, detail: String },
    #[error(transparent)]
    Bus(#[from] BusError),
}

/// Recorder settings.
#[derive(Debug, Clone, PartialEq)]
pub struct RecorderOptions {
    /// Uncompressed size at which a chunk is closed, bytes.
    pub chunk_size: u64,
    /// A chunk is also closed (and the file flushed) every this many steps.
    pub flush_every_steps: u64,
    /// zstd level (1 fast .. 19 small).
    pub zstd_level: u32,
}

impl Default for RecorderOptions {
    fn default() -> Self {
        Self {
            chunk_size: 4 << 20,
            flush_every_steps: 50,
            zstd_level: 1,
        }
    }
}

/// What the recorder wrote.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecordSummary {
    pub path: PathBuf,
    pub messages: u64,
    pub steps: u64,
}

/// Pushes the encoded `Cmd::Msg`s of some messages (run on the writer thread).
type Encoder = Box<dyn FnOnce(&mut Vec<Cmd>) + Send>;

enum Cmd {
    Msg {
        channel: u16,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        data: Vec<u8>,
    },
    /// Messages taken in one step, encoded into `Msg`s on the writer thread: JSON and
    /// Foxglove encoding stay off the lockstep's critical path, and the order is still the
    /// recorder's (the closure pushes its messages in place).
    Encode(Encoder),
    Flush,
}

impl Cmd {
    /// A message on `channel` stamped from its header (`publish_time`, sequence) and the step
    /// it was recorded in (`log_time`, ns).
    fn msg(channel: u16, h: &Header, log_time: u64, data: Vec<u8>) -> Cmd {
        Cmd::Msg {
            channel,
            sequence: h.seq as u32,
            log_time,
            publish_time: h.stamp_ns,
            data,
        }
    }
}

type McapWriter = mcap::Writer<BufWriter<File>>;

/// Registers schemas and channels up front (ids in table order: deterministic).
struct Channels<'a> {
    writer: &'a mut McapWriter,
    schemas: BTreeMap<String, u16>,
    path: &'a Path,
}

impl Channels<'_> {
    fn channel(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema: serde_json::Value,
    ) -> Result<u16, RecordError> {
        let schema_id = match self.schemas.get(schema_name) {
            Some(id) => *id,
            None => {
                let data = serde_json::to_vec(&schema).map_err(|e| mcap_err(self.path, e))?;
                let id = self
                    .writer
                    .add_schema(schema_name, "jsonschema", &data)
                    .map_err(|e| mcap_err(self.path, e))?;
                self.schemas.insert(schema_name.to_string(), id);
                id
            }
        };
        self.writer
            .add_channel(schema_id, topic, "json", &BTreeMap::new())
            .map_err(|e| mcap_err(self.path, e))
    }
}

fn mcap_err(path: &Path, e: impl std::fmt::Display) -> RecordError {
    RecordError::Mcap {
        path: path.to_path_buf(),
        detail: e.to_string(),
    }
}

/// A derived view of a message (a Foxglove type on its own channel).
type View<T> = fn(&T) -> Vec<u8>;

trait Topic {
    fn record(&mut self, step: &Step, out: &mut Vec<Cmd>);
}

struct JsonTopic<T: Message + JsonMessage> {
    sub: Subscriber<T>,
    channel: u16,
    views: Vec<(u16, View<T>)>,
}

impl<T: Message + JsonMessage + Send> Topic for JsonTopic<T> {
    fn record(&mut self, step: &Step, out: &mut Vec<Cmd>) {
        let msgs: Vec<T> = self.sub.take(step);
        if msgs.is_empty() {
            return;
        }
        let channel = self.channel;
        let views = self.views.clone();
        let log_time = step.time_ns;
        out.push(Cmd::Encode(Box::new(move |out: &mut Vec<Cmd>| {
            encode_json_messages(msgs, channel, &views, log_time, out)
        })));
    }
}

/// The `Msg`s of one topic's messages of one step: its JSON, then each view.
fn encode_json_messages<T: Message + JsonMessage>(
    msgs: Vec<T>,
    channel: u16,
    views: &[(u16, View<T>)],
    log_time: u64,
    out: &mut Vec<Cmd>,
) {
    // `take` orders by (step, stamp, seq); messages of two publishers that tie on all
    // three are put in the order of their JSON text, so the file never depends on which
    // publisher's sample arrived first.
    let mut msgs: Vec<(Header, Vec<u8>, T)> = msgs
        .into_iter()
        .map(|m| (*m.header(), m.to_json().to_string().into_bytes(), m))
        .collect();
    msgs.sort_by(|a, b| {
        (a.0.step, a.0.stamp_ns, a.0.seq, &a.1).cmp(&(b.0.step, b.0.stamp_ns, b.0.seq, &b.1))
    });
    for (h, json, m) in msgs {
        let mut push =
            |channel: u16, data: Vec<u8>| out.push(Cmd::msg(channel, &h, log_time, data));
        push(channel, json);
        for (ch, view) in views {
            push(*ch, view(&m));
        }
    }
}

struct FlsTopic {
    sub: FlsSubscriber,
    header_channel: u16,
    image_channel: u16,
    tf_channel: u16,
}

impl Topic for FlsTopic {
    fn record(&mut self, step: &Step, out: &mut Vec<Cmd>) {
        let (hc, ic, tc) = (self.header_channel, self.image_channel, self.tf_channel);
        let log_time = step.time_ns;
        // The samples are copied out of shared memory here and encoded on the writer thread.
        self.sub.visit(step, |h, samples| {
            let (h, samples) = (*h, samples.to_vec());
            out.push(Cmd::Encode(Box::new(move |out: &mut Vec<Cmd>| {
                let hh = h.header;
                let mut push =
                    |channel: u16, data: Vec<u8>| out.push(Cmd::msg(channel, &hh, log_time, data));
                push(hc, h.to_json().to_string().into_bytes());
                push(
                    ic,
                    foxglove::raw_image_mono8(
                        hh.stamp_ns,
                        "fls",
                        h.num_beams,
                        h.num_samples,
                        &samples,
                    ),
                );
                push(
                    tc,
                    foxglove::frame_transform(
                        hh.stamp_ns,
                        "vehicle",
                        "fls",
                        &h.mounting.position_body_m,
                        &mounting_rpy(&h.mounting),
                    ),
                );
            })));
        });
    }
}

/// A [`Mounting`]'s pitch is positive *down* (sensor to body = Rz(yaw) Ry(-pitch) Rx(roll)):
/// as plain roll-pitch-yaw for [`foxglove::quat_from_rpy`] the pitch changes sign.
fn mounting_rpy(m: &Mounting) -> [f64; 3] {
    [
        m.orientation_rad[0],
        -m.orientation_rad[1],
        m.orientation_rad[2],
    ]
}

fn nav_pose(m: &NavState) -> Vec<u8> {
    foxglove::pose_in_frame(
        m.header.stamp_ns,
        "world",
        &m.position_ned_m,
        &m.orientation_rad,
    )
}
fn nav_tf(m: &NavState) -> Vec<u8> {
    foxglove::frame_transform(
        m.header.stamp_ns,
        "world",
        "vehicle",
        &m.position_ned_m,
        &m.orientation_rad,
    )
}
fn truth_pose(m: &SimTruth) -> Vec<u8> {
    foxglove::pose_in_frame(
        m.header.stamp_ns,
        "world",
        &m.position_ned_m,
        &m.orientation_rad,
    )
}
fn truth_tf(m: &SimTruth) -> Vec<u8> {
    foxglove::frame_transform(
        m.header.stamp_ns,
        "world",
        "vehicle_truth",
        &m.position_ned_m,
        &m.orientation_rad,
    )
}
fn mb_cloud(m: &MultibeamScan) -> Vec<u8> {
    let n = (m.num_beams as usize).min(MB_MAX_BEAMS);
    let points: Vec<foxglove::CloudPoint> = m.beams[..n]
        .iter()
        .filter(|b| b.range_m > 0.0)
        .map(|b| foxglove::CloudPoint {
            xyz: [
                b.range_m * b.angle_rad.cos(),
                b.range_m * b.angle_rad.sin(),
                0.0,
            ],
            intensity: b.intensity,
            angle_rad: b.angle_rad,
            range_m: b.range_m,
        })
        .collect();
    foxglove::point_cloud(m.header.stamp_ns, "multibeam", &points)
}
fn mb_tf(m: &MultibeamScan) -> Vec<u8> {
    foxglove::frame_transform(
        m.header.stamp_ns,
        "vehicle",
        "multibeam",
        &m.mounting.position_body_m,
        &mounting_rpy(&m.mounting),
    )
}

/// Topics written besides the services: `<service>/<view>` for Foxglove types and `tf`.
pub const TF_TOPIC: &str = "tf";

/// Records every service of a namespace into one MCAP file. Lives on the thread of the
/// [`BusNode`] it subscribes with; encoding, compression and file writes run on a writer
/// thread, which gets one batch per step.
pub struct Recorder {
    topics: Vec<Box<dyn Topic>>,
    tx: Option<SyncSender<Vec<Cmd>>>,
    /// Returns the number of messages written.
    writer: Option<JoinHandle<Result<u64, RecordError>>>,
    path: PathBuf,
    options: RecorderOptions,
    steps: u64,
    messages: u64,
}

impl Recorder {
    /// Creates `path` (parent directories too) and subscribes to every recorded service.
    /// Create it before the node is ready, so the first step is recorded complete.
    pub fn create(
        node: &BusNode,
        path: &Path,
        options: RecorderOptions,
        metadata: &BTreeMap<String, String>,
    ) -> Result<Recorder, RecordError> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| RecordError::Io {
                path: dir.to_path_buf(),
                error: e,
            })?;
        }
        let file = File::create(path).map_err(|e| RecordError::Io {
            path: path.to_path_buf(),
            error: e,
        })?;
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(options.zstd_level)
            .compression_threads(0)
            .chunk_size(Some(options.chunk_size))
            .profile("")
            .library("catena-bus")
            .create(BufWriter::with_capacity(1 << 20, file))
            .map_err(|e| mcap_err(path, e))?;
        if !metadata.is_empty() {
            writer
                .write_metadata(&mcap::records::Metadata {
                    name: "catena".into(),
                    metadata: metadata.clone(),
                })
                .map_err(|e| mcap_err(path, e))?;
        }
        let mut ch = Channels {
            writer: &mut writer,
            schemas: BTreeMap::new(),
            path,
        };
        let tf = ch.channel(
            TF_TOPIC,
            "foxglove.FrameTransform",
            foxglove::frame_transform_schema(),
        )?;
        let mut topics: Vec<Box<dyn Topic>> = Vec::new();

        fn json_topic<T: Message + JsonMessage + Send>(
            node: &BusNode,
            ch: &mut Channels,
            service: &str,
            views: Vec<(u16, View<T>)>,
        ) -> Result<Box<dyn Topic>, RecordError> {
            let channel = ch.channel(service, T::SCHEMA_NAME, T::json_schema())?;
            Ok(Box::new(JsonTopic::<T> {
                sub: node.subscriber::<T>(service)?,
                channel,
                views,
            }))
        }
        let pose_schema = foxglove::pose_in_frame_schema;

        topics.push(json_topic::<ClockStep>(
            node,
            &mut ch,
            services::CLOCK,
            vec![],
        )?);
        let truth_pose_ch = ch.channel("sim/truth/pose", "foxglove.PoseInFrame", pose_schema())?;
        topics.push(json_topic::<SimTruth>(
            node,
            &mut ch,
            services::SIM_TRUTH,
            vec![(truth_pose_ch, truth_pose), (tf, truth_tf)],
        )?);
        topics.push(json_topic::<Ahrs>(node, &mut ch, services::AHRS, vec![])?);
        topics.push(json_topic::<Depth>(node, &mut ch, services::DEPTH, vec![])?);
        topics.push(json_topic::<Dvl>(node, &mut ch, services::DVL, vec![])?);
        let header_channel = ch.channel(
            services::FLS,
            FlsFrameHeader::SCHEMA_NAME,
            FlsFrameHeader::json_schema(),
        )?;
        let image_channel = ch.channel(
            "sensors/fls/image",
            "foxglove.RawImage",
            foxglove::raw_image_schema(),
        )?;
        topics.push(Box::new(FlsTopic {
            sub: node.fls_subscriber()?,
            header_channel,
            image_channel,
            tf_channel: tf,
        }));
        let cloud_ch = ch.channel(
            "sensors/multibeam/cloud",
            "foxglove.PointCloud",
            foxglove::point_cloud_schema(),
        )?;
        topics.push(json_topic::<MultibeamScan>(
            node,
            &mut ch,
            services::MULTIBEAM,
            vec![(cloud_ch, mb_cloud), (tf, mb_tf)],
        )?);
        let nav_pose_ch = ch.channel("nav/state/pose", "foxglove.PoseInFrame", pose_schema())?;
        topics.push(json_topic::<NavState>(
            node,
            &mut ch,
            services::NAV,
            vec![(nav_pose_ch, nav_pose), (tf, nav_tf)],
        )?);
        topics.push(json_topic::<LandmarkMap>(
            node,
            &mut ch,
            services::NAV_LANDMARKS,
            vec![],
        )?);
        topics.push(json_topic::<LinkDetections>(
            node,
            &mut ch,
            services::LINK_DETECTIONS,
            vec![],
        )?);
        topics.push(json_topic::<BlobHypotheses>(
            node,
            &mut ch,
            services::BLOBS,
            vec![],
        )?);
        topics.push(json_topic::<Waypoints>(
            node,
            &mut ch,
            services::WAYPOINTS,
            vec![],
        )?);
        topics.push(json_topic::<PlannerCommand>(
            node,
            &mut ch,
            services::PLANNER_COMMAND,
            vec![],
        )?);
        topics.push(json_topic::<ControllerGoal>(
            node,
            &mut ch,
            services::CONTROLLER_GOAL,
            vec![],
        )?);
        topics.push(json_topic::<ControllerStatus>(
            node,
            &mut ch,
            services::CONTROLLER_STATUS,
            vec![],
        )?);
        topics.push(json_topic::<ThrusterSetpoints>(
            node,
            &mut ch,
            services::THRUSTERS,
            vec![],
        )?);
        topics.push(json_topic::<MissionStatus>(
            node,
            &mut ch,
            services::MISSION_STATUS,
            vec![],
        )?);

        // One batch per step: the writer thread wakes once per step, not once per message. At
        // most 64 steps wait (0.64 s at 100 Hz): what a crash of this process can lose.
        let (tx, rx) = std::sync::mpsc::sync_channel::<Vec<Cmd>>(64);
        let wpath = path.to_path_buf();
        // In lockstep the writer (zstd) is a background worker like the FLS renderer.
        let nice = node.config().clock.worker_nice();
        let handle = std::thread::Builder::new()
            .name("mcap-writer".into())
            .spawn(move || {
                crate::os::background_worker("mcap-writer", nice);
                write_loop(writer, rx, &wpath)
            })
            .map_err(|e| RecordError::Io {
                path: path.to_path_buf(),
                error: e,
            })?;
        Ok(Recorder {
            topics,
            tx: Some(tx),
            writer: Some(handle),
            path: path.to_path_buf(),
            options,
            steps: 0,
            messages: 0,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes every message consumable in `step`. Call once per step, in step order.
    pub fn record(&mut self, step: &Step) -> Result<(), RecordError> {
        let mut batch = Vec::new();
        for t in &mut self.topics {
            t.record(step, &mut batch);
        }
        self.steps += 1;
        if self.options.flush_every_steps > 0
            && self.steps.is_multiple_of(self.options.flush_every_steps)
        {
            batch.push(Cmd::Flush);
        }
        if batch.is_empty() {
            return Ok(());
        }
        self.send(batch)
    }

    fn send(&mut self, batch: Vec<Cmd>) -> Result<(), RecordError> {
        let ok = self.tx.as_ref().is_some_and(|tx| tx.send(batch).is_ok());
        if ok {
            Ok(())
        } else {
            // The writer thread stopped: report its error.
            Err(self
                .join_writer()
                .err()
                .unwrap_or_else(|| mcap_err(&self.path, "the writer thread stopped")))
        }
    }

    /// Closes the channel and waits for the writer; adds the messages it wrote.
    fn join_writer(&mut self) -> Result<(), RecordError> {
        self.tx = None;
        match self.writer.take() {
            Some(h) => match h.join() {
                Ok(r) => {
                    self.messages += r?;
                    Ok(())
                }
                Err(_) => Err(mcap_err(&self.path, "the writer thread panicked")),
            },
            None => Ok(()),
        }
    }

    /// Writes the summary and closes the file.
    pub fn finish(mut self) -> Result<RecordSummary, RecordError> {
        self.join_writer()?;
        Ok(RecordSummary {
            path: self.path.clone(),
            messages: self.messages,
            steps: self.steps,
        })
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if let Err(e) = self.join_writer() {
            tracing::warn!("closing {}: {e}", self.path.display());
        }
    }
}

fn write_loop(mut w: McapWriter, rx: Receiver<Vec<Cmd>>, path: &Path) -> Result<u64, RecordError> {
    let mut written = 0u64;
    let mut encoded = Vec::new();
    for cmd in rx.into_iter().flatten() {
        match cmd {
            Cmd::Msg { .. } => write_msg(&mut w, cmd, path, &mut written)?,
            Cmd::Encode(f) => {
                f(&mut encoded);
                for m in encoded.drain(..) {
                    write_msg(&mut w, m, path, &mut written)?;
                }
            }
            Cmd::Flush => w.flush().map_err(|e| mcap_err(path, e))?,
        }
    }
    w.finish().map_err(|e| mcap_err(path, e))?;
    let buf = w.into_inner();
    let file = buf.into_inner().map_err(|e| RecordError::Io {
        path: path.to_path_buf(),
        error: e.into_error(),
    })?;
    file.sync_all().map_err(|e| RecordError::Io {
        path: path.to_path_buf(),
        error: e,
    })?;
    Ok(written)
}

/// Writes a `Cmd::Msg` (other commands are handled by [`write_loop`]).
fn write_msg(
    w: &mut McapWriter,
    cmd: Cmd,
    path: &Path,
    written: &mut u64,
) -> Result<(), RecordError> {
    if let Cmd::Msg {
        channel,
        sequence,
        log_time,
        publish_time,
        data,
    } = cmd
    {
        w.write_to_known_channel(
            &MessageHeader {
                channel_id: channel,
                sequence,
                log_time,
                publish_time,
            },
            &data,
        )
        .map_err(|e| mcap_err(path, e))?;
        *written += 1;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Reading
// ---------------------------------------------------------------------------------------------

/// One topic of a log.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicInfo {
    pub topic: String,
    pub schema: String,
    pub message_encoding: String,
    pub messages: u64,
    /// First and last `log_time`, ns.
    pub first_ns: u64,
    pub last_ns: u64,
}

/// What `catena log info` shows.
#[derive(Debug, Clone, PartialEq)]
pub struct LogInfo {
    pub path: PathBuf,
    pub file_bytes: u64,
    /// Topics sorted by name (channels without messages included).
    pub topics: Vec<TopicInfo>,
    pub messages: u64,
    /// Earliest and latest `log_time` over all messages, ns.
    pub start_ns: Option<u64>,
    pub end_ns: Option<u64>,
    /// Metadata records (name -> entries).
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// True when the file ends with its summary and end magic (closed cleanly).
    pub complete: bool,
    /// Why reading stopped early: everything up to the last complete chunk was read.
    pub problem: Option<LogProblem>,
}

/// Why reading a log stopped before its end.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogProblem {
    /// The bytes read are wrong (a chunk's CRC, a record that does not parse): the file was
    /// damaged. `false`: it only ends early, as the log of a killed run does.
    pub damaged: bool,
    pub message: String,
}

impl std::fmt::Display for LogProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

/// Reads `path` from start to end (streaming, not all in memory), validating each chunk's CRC
/// before using it. A truncated file yields everything up to its last complete chunk and a
/// `problem`; only a file that is not MCAP at all is an error.
pub fn read_log_info(path: &Path) -> Result<LogInfo, RecordError> {
    let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
    let mut channels: BTreeMap<u16, (String, u16, String)> = BTreeMap::new();
    let mut stats: BTreeMap<u16, (u64, u64, u64)> = BTreeMap::new();
    let mut metadata = BTreeMap::new();
    let (file_bytes, problem) = read_records(path, |record| match record {
        mcap::records::Record::Schema { header, .. } => {
            schemas.insert(header.id, header.name);
        }
        mcap::records::Record::Channel(c) => {
            channels.insert(c.id, (c.topic, c.schema_id, c.message_encoding));
        }
        mcap::records::Record::Message { header, .. } => {
            let e = stats.entry(header.channel_id).or_insert((0, u64::MAX, 0));
            e.0 += 1;
            e.1 = e.1.min(header.log_time);
            e.2 = e.2.max(header.log_time);
        }
        mcap::records::Record::Metadata(m) => {
            metadata.insert(m.name, m.metadata);
        }
        _ => {}
    })?;
    let mut topics: Vec<TopicInfo> = channels
        .iter()
        .map(|(id, (topic, schema_id, enc))| {
            let (n, first, last) = stats.get(id).copied().unwrap_or((0, 0, 0));
            TopicInfo {
                topic: topic.clone(),
                schema: schemas.get(schema_id).cloned().unwrap_or_default(),
                message_encoding: enc.clone(),
                messages: n,
                first_ns: if n > 0 { first } else { 0 },
                last_ns: last,
            }
        })
        .collect();
    topics.sort_by(|a, b| a.topic.cmp(&b.topic));
    let messages = topics.iter().map(|t| t.messages).sum();
    let with = || topics.iter().filter(|t| t.messages > 0);
    Ok(LogInfo {
        path: path.to_path_buf(),
        file_bytes,
        start_ns: with().map(|t| t.first_ns).min(),
        end_ns: with().map(|t| t.last_ns).max(),
        messages,
        complete: problem.is_none(),
        problem,
        metadata,
        topics,
    })
}

/// One logged message, as [`read_log_messages`] hands it over.
#[derive(Debug, Clone, PartialEq)]
pub struct LoggedMessage<'a> {
    pub topic: &'a str,
    pub schema: &'a str,
    pub message_encoding: &'a str,
    /// Bus time of the message, ns.
    pub log_time_ns: u64,
    pub data: &'a [u8],
}

/// Streams the messages of `path` whose topic `want` accepts to `f`, in file order, validating
/// each chunk's CRC first. Returns the reason reading stopped early for a truncated file
/// (everything up to its last complete chunk was delivered); only a file that is not MCAP at
/// all is an error.
pub fn read_log_messages(
    path: &Path,
    mut want: impl FnMut(&str) -> bool,
    mut f: impl FnMut(LoggedMessage<'_>),
) -> Result<Option<LogProblem>, RecordError> {
    let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
    // channel id -> (topic, schema name, encoding), for the wanted channels only.
    let mut channels: BTreeMap<u16, (String, String, String)> = BTreeMap::new();
    let (_, problem) = read_records(path, |record| match record {
        mcap::records::Record::Schema { header, .. } => {
            schemas.insert(header.id, header.name);
        }
        mcap::records::Record::Channel(c) if want(&c.topic) => {
            let schema = schemas.get(&c.schema_id).cloned().unwrap_or_default();
            channels.insert(c.id, (c.topic, schema, c.message_encoding));
        }
        mcap::records::Record::Message { header, data } => {
            if let Some((topic, schema, enc)) = channels.get(&header.channel_id) {
                f(LoggedMessage {
                    topic,
                    schema,
                    message_encoding: enc,
                    log_time_ns: header.log_time,
                    data: &data,
                });
            }
        }
        _ => {}
    })?;
    Ok(problem)
}

/// Reads every record of `path` (chunks decompressed, CRCs checked first) into `f`. Returns
/// the file size and, for a file cut short, why reading stopped.
fn read_records(
    path: &Path,
    mut f: impl FnMut(mcap::records::Record<'_>),
) -> Result<(u64, Option<LogProblem>), RecordError> {
    let io_err = |e: std::io::Error| RecordError::Io {
        path: path.to_path_buf(),
        error: e,
    };
    let mut file = File::open(path).map_err(io_err)?;
    let file_bytes = file.metadata().map_err(io_err)?.len();
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(1 << 30),
    );
    let mut problem = None;
    let mut records = 0u64;
    // Bytes handed to the reader so far: a damage lies at or before this offset.
    let mut fed = 0u64;
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(n)) => {
                let buf = reader.insert(n);
                let got = file.read(buf).map_err(io_err)?;
                reader.notify_read(got);
                fed += got as u64;
            }
            Ok(LinearReadEvent::Record { opcode, data }) => {
                records += 1;
                match mcap::parse_record(opcode, data) {
                    Ok(r) => f(r),
                    Err(e) => {
                        problem = Some(LogProblem {
                            damaged: true,
                            message: format!(
                                "damaged: bad record after {records} records (before byte {fed}): {e}"
                            ),
                        });
                        break;
                    }
                }
            }
            Err(e) => {
                if records == 0 {
                    return Err(mcap_err(path, e));
                }
                problem = Some(match e {
                    // The log of a killed run: its last chunk is cut short, or still has the
                    // placeholder length the writer fills in when the chunk is closed.
                    mcap::McapError::UnexpectedEof | mcap::McapError::UnexpectedEoc => LogProblem {
                        damaged: false,
                        message: format!(
                            "file ends early ({file_bytes} bytes): read up to its last complete chunk"
                        ),
                    },
                    e => LogProblem {
                        damaged: true,
                        message: format!(
                            "damaged before byte {fed} of {file_bytes}: {e}: read up to the last complete chunk before it"
                        ),
                    },
                });
                break;
            }
        }
    }
    Ok((file_bytes, problem))
}
