//! The recording summary behind `roadtruth inspect` and the service's `index` job: what is in a
//! recording, which topics play which role, and what looks unhealthy.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::source::{Body, Warning};
use crate::stream::{Payload, Recording};

/// What role a message type can play in the pipeline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TypeRole {
    Lidar,
    Image,
    CameraInfo,
    Gnss,
    Odometry,
    Tf,
    Imu,
}

impl TypeRole {
    /// Classifies a type name, written either `pkg/Type` or `pkg/msg/Type`.
    #[must_use]
    pub fn of(message_type: &str) -> Option<Self> {
        let (pkg, name) = split_type(message_type);
        Some(match (pkg, name) {
            ("sensor_msgs", "PointCloud2") | ("velodyne_msgs", "VelodyneScan") => Self::Lidar,
            ("sensor_msgs", "Image" | "CompressedImage") => Self::Image,
            ("sensor_msgs", "CameraInfo") => Self::CameraInfo,
            ("sensor_msgs", "NavSatFix") => Self::Gnss,
            ("nav_msgs", "Odometry") => Self::Odometry,
            ("tf2_msgs" | "tf", "TFMessage") => Self::Tf,
            ("sensor_msgs", "Imu") => Self::Imu,
            _ => return None,
        })
    }
}

/// `pkg/msg/Type` or `pkg/Type` → (`pkg`, `Type`).
#[must_use]
pub fn split_type(message_type: &str) -> (&str, &str) {
    let mut parts = message_type.split('/');
    let pkg = parts.next().unwrap_or("");
    let name = parts.next_back().unwrap_or("");
    (pkg, name)
}

/// One topic of the summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TopicSummary {
    pub name: String,
    #[serde(rename = "type")]
    pub message_type: String,
    pub encoding: crate::source::Encoding,
    pub count: u64,
    pub first_stamp_ns: Option<i64>,
    pub last_stamp_ns: Option<i64>,
    /// Messages per second over the topic's own time span (`None` below two messages).
    pub rate_hz: Option<f64>,
    /// Median spacing between consecutive messages, seconds.
    pub median_period_s: Option<f64>,
    /// Longest spacing between consecutive messages, seconds.
    pub max_gap_s: Option<f64>,
    /// Largest |header stamp − log time| seen, milliseconds.
    pub max_header_skew_ms: Option<f64>,
    /// Whether roadtruth has a decoder for the type.
    pub decodable: bool,
    /// For clouds: whether the first one carried rings / per-point times, and its size.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cloud: Option<CloudFacts>,
    /// For images: the first image's size.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub image: Option<ImageFacts>,
}

/// What the first cloud of a lidar topic looked like.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct CloudFacts {
    pub points: usize,
    /// Whether the recording's clouds carry a ring field.
    pub has_ring: bool,
    /// Rings in the first cloud: carried, or derived from its geometry when absent.
    pub rings: usize,
    pub has_time: bool,
}

/// What the first image of a camera topic looked like.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ImageFacts {
    pub width: u32,
    pub height: u32,
    pub encoding: String,
}

/// A camera: its image topic and the CameraInfo topic paired with it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct CameraRole {
    pub image: String,
    pub camera_info: Option<String>,
}

/// Which topics play which role (discovered; the user can override them downstream).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Roles {
    pub lidar: Option<String>,
    pub camera: Option<CameraRole>,
    pub gnss: Option<String>,
    pub odometry: Option<String>,
    pub imu: Option<String>,
    pub tf: Vec<String>,
}

/// Everything `roadtruth inspect` reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub path: String,
    pub format: String,
    pub format_detail: crate::source::Format,
    pub size_bytes: u64,
    pub message_count: u64,
    pub start_ns: Option<i64>,
    pub end_ns: Option<i64>,
    pub duration_s: f64,
    /// Sorted by name.
    pub topics: Vec<TopicSummary>,
    pub roles: Roles,
    /// GNSS fixes seen with a valid position, out of all GNSS messages.
    pub gnss_fixes: u64,
    pub warnings: Vec<Warning>,
}

/// Health thresholds of the summary.
#[derive(Debug, Clone, Copy)]
pub struct SummaryParams {
    /// A gap longer than this many median periods is reported.
    pub gap_factor: f64,
    /// A header stamp further than this from the log time is reported, milliseconds.
    pub max_skew_ms: f64,
    /// Read only this much of the recording from its first message (s): enough to discover
    /// the roles of a long drive without reading all of it; counts and rates then cover
    /// that span only.
    pub max_seconds: Option<f64>,
}

impl Default for SummaryParams {
    fn default() -> Self {
        Self {
            gap_factor: 3.0,
            max_skew_ms: 100.0,
            max_seconds: None,
        }
    }
}

#[derive(Default)]
struct TopicAcc {
    times: Vec<i64>,
    max_skew_ns: Option<i64>,
    cloud: Option<CloudFacts>,
    image: Option<ImageFacts>,
}

impl Summary {
    /// Reads every message of `recording` once (headers only, plus the first cloud and image of
    /// each topic and every GNSS fix) and builds the summary.
    pub fn of(recording: &Recording, params: SummaryParams) -> Result<Self> {
        Self::of_with_progress(recording, params, &mut |_| {})
    }

    /// [`Summary::of`], calling `progress` with the number of messages read so far (every
    /// 1024 messages and at the end), for a progress display on long recordings.
    pub fn of_with_progress(
        recording: &Recording,
        params: SummaryParams,
        progress: &mut dyn FnMut(u64),
    ) -> Result<Self> {
        Self::of_with(recording, params, progress, &mut |_, _| {})
    }

    /// The summary of the first `seconds` of `recording` (from its first message), for
    /// discovering the topics' roles without reading a long drive twice: counts, rates and
    /// health warnings cover that span only. A role whose topics sent nothing in the span
    /// (a GNSS receiver still without a fix, say) goes to a declared channel of its type,
    /// first by name, so a late topic is not lost.
    pub fn sampled(recording: &Recording, seconds: f64) -> Result<Self> {
        let params = SummaryParams {
            max_seconds: Some(seconds),
            ..SummaryParams::default()
        };
        let mut summary = Self::of(recording, params)?;
        let declared = |role: TypeRole| {
            summary
                .topics
                .iter()
                .find(|t| TypeRole::of(&t.message_type) == Some(role))
                .map(|t| t.name.clone())
        };
        let roles = Roles {
            lidar: summary
                .roles
                .lidar
                .clone()
                .or_else(|| declared(TypeRole::Lidar)),
            gnss: summary
                .roles
                .gnss
                .clone()
                .or_else(|| declared(TypeRole::Gnss)),
            odometry: summary
                .roles
                .odometry
                .clone()
                .or_else(|| declared(TypeRole::Odometry)),
            imu: summary
                .roles
                .imu
                .clone()
                .or_else(|| declared(TypeRole::Imu)),
            camera: summary.roles.camera.clone().or_else(|| {
                declared(TypeRole::Image).map(|image| CameraRole {
                    camera_info: camera_info_for(&summary.topics, &image),
                    image,
                })
            }),
            tf: summary.roles.tf.clone(),
        };
        summary.roles = roles;
        Ok(summary)
    }

    /// [`Summary::of_with_progress`], also handing every decoded GNSS fix to `on_gnss` with
    /// its topic, in the recording's order: the summary decodes them anyway, so a caller that
    /// wants the track (the service's index job) need not read the recording a second time.
    pub fn of_with(
        recording: &Recording,
        params: SummaryParams,
        progress: &mut dyn FnMut(u64),
        on_gnss: &mut dyn FnMut(&str, &roadtruth_types::GnssFix),
    ) -> Result<Self> {
        let channels = recording.channels();
        let mut acc: Vec<TopicAcc> = channels.iter().map(|_| TopicAcc::default()).collect();
        let mut gnss_fixes = 0u64;
        let mut gnss_messages = 0u64;
        let mut undecodable: BTreeMap<String, String> = BTreeMap::new();
        let all = vec![true; channels.len()];
        let mut read = 0u64;
        let mut first: Option<i64> = None;
        let limit_ns = params.max_seconds.map(|s| (s * 1e9) as i64);
        for item in recording.raw_messages(&all) {
            let m = item?;
            let t0 = *first.get_or_insert(m.log_time.ns());
            if limit_ns.is_some_and(|l| m.log_time.ns() - t0 > l) {
                break;
            }
            read += 1;
            if read.is_multiple_of(1024) {
                progress(read);
            }
            let Some(ch) = channels.get(m.channel as usize) else {
                continue;
            };
            let a = &mut acc[m.channel as usize];
            a.times.push(m.log_time.ns());
            let role = TypeRole::of(&ch.message_type);
            let header_stamp = match &m.body {
                Body::Decoded(p) => p.header_stamp(),
                Body::Raw(bytes) => {
                    crate::msg::header(&ch.message_type, ch.encoding, bytes).map(|h| h.stamp)
                }
            };
            if let Some(h) = header_stamp {
                let skew = (h.ns() - m.log_time.ns()).abs();
                a.max_skew_ns = Some(a.max_skew_ns.map_or(skew, |s| s.max(skew)));
            }
            let wants_payload = match role {
                Some(TypeRole::Lidar) => a.cloud.is_none(),
                Some(TypeRole::Image) => a.image.is_none(),
                Some(TypeRole::Gnss) => true,
                _ => false,
            };
            if !wants_payload {
                continue;
            }
            let topic = ch.topic.clone();
            let message_type = ch.message_type.clone();
            match recording.decode_as_recorded(m) {
                Ok(msg) => match msg.payload {
                    Payload::PointCloud(mut c) => {
                        let has_ring = c.ring.is_some();
                        if !has_ring {
                            c.ring = crate::rings::derive_rings(&c.points);
                        }
                        a.cloud = Some(CloudFacts {
                            points: c.len(),
                            has_ring,
                            rings: c.ring_count(),
                            has_time: c.time_offset_s.is_some(),
                        });
                    }
                    Payload::Image(i) => {
                        a.image = Some(ImageFacts {
                            width: i.width,
                            height: i.height,
                            encoding: format!("{:?}", i.encoding).to_lowercase(),
                        });
                    }
                    Payload::CompressedImage(i) => {
                        a.image = image_size(&i).map(|(width, height)| ImageFacts {
                            width,
                            height,
                            encoding: format!("{:?}", i.format).to_lowercase(),
                        });
                    }
                    Payload::Gnss(g) => {
                        on_gnss(&topic, &g);
                        gnss_messages += 1;
                        if g.status.has_fix()
                            && g.latitude_deg.is_finite()
                            && g.longitude_deg.is_finite()
                        {
                            gnss_fixes += 1;
                        }
                    }
                    _ => {}
                },
                Err(e) => {
                    undecodable
                        .entry(topic)
                        .or_insert_with(|| format!("{message_type}: {e}"));
                }
            }
        }

        progress(read);
        let mut topics: Vec<TopicSummary> = channels
            .iter()
            .zip(acc)
            .map(|(ch, a)| topic_summary(ch, a, recording.is_decodable(ch.id)))
            .collect();
        topics.sort_by(|a, b| a.name.cmp(&b.name));

        let info = recording.info();
        let start_ns = topics.iter().filter_map(|t| t.first_stamp_ns).min();
        let end_ns = topics.iter().filter_map(|t| t.last_stamp_ns).max();
        let duration_s = match (start_ns, end_ns) {
            (Some(s), Some(e)) => seconds_between(s, e),
            _ => 0.0,
        };
        let roles = discover_roles(&topics);
        let sink = recording.warning_sink();
        for w in health_warnings(&topics, &roles, gnss_messages, gnss_fixes, params) {
            sink.push(w);
        }
        for (topic, why) in undecodable {
            sink.push(Warning::new(
                "undecodable_messages",
                format!("{topic}: {why}"),
            ));
        }
        Ok(Self {
            path: info.path.display().to_string(),
            format: info.format.name().to_owned(),
            format_detail: info.format.clone(),
            size_bytes: info.size_bytes,
            message_count: topics.iter().map(|t| t.count).sum(),
            start_ns,
            end_ns,
            duration_s,
            topics,
            roles,
            gnss_fixes,
            warnings: recording.warnings(),
        })
    }
}

/// Width and height of a compressed image from its header, without decoding pixels.
fn image_size(image: &roadtruth_types::CompressedImage) -> Option<(u32, u32)> {
    let format = match image.format {
        roadtruth_types::CompressedFormat::Png => image::ImageFormat::Png,
        roadtruth_types::CompressedFormat::Jpeg => image::ImageFormat::Jpeg,
        roadtruth_types::CompressedFormat::Other(_) => return None,
    };
    image::ImageReader::with_format(std::io::Cursor::new(&image.data), format)
        .into_dimensions()
        .ok()
}

fn topic_summary(ch: &crate::source::Channel, a: TopicAcc, decodable: bool) -> TopicSummary {
    let mut times = a.times;
    // Log times come sorted from the stream; sort anyway so a reader bug cannot skew periods.
    times.sort_unstable();
    let count = times.len() as u64;
    let first = times.first().copied();
    let last = times.last().copied();
    let mut periods: Vec<i64> = times.windows(2).map(|w| w[1] - w[0]).collect();
    periods.sort_unstable();
    let median_period_s = (!periods.is_empty()).then(|| periods[periods.len() / 2] as f64 * 1e-9);
    let max_gap_s = periods.last().map(|&p| p as f64 * 1e-9);
    let rate_hz = match (first, last) {
        (Some(f), Some(l)) if count >= 2 && l > f => {
            Some((count - 1) as f64 / ((l - f) as f64 * 1e-9))
        }
        _ => None,
    };
    TopicSummary {
        name: ch.topic.clone(),
        message_type: ch.message_type.clone(),
        encoding: ch.encoding,
        count,
        first_stamp_ns: first,
        last_stamp_ns: last,
        rate_hz,
        median_period_s,
        max_gap_s,
        max_header_skew_ms: a.max_skew_ns.map(|s| s as f64 * 1e-6),
        decodable,
        cloud: a.cloud,
        image: a.image,
    }
}

/// Picks one topic per role: the busiest of its type, ties by name (so the choice is stable).
fn discover_roles(topics: &[TopicSummary]) -> Roles {
    let busiest = |role: TypeRole| {
        topics
            .iter()
            .filter(|t| TypeRole::of(&t.message_type) == Some(role) && t.count > 0)
            .max_by(|a, b| a.count.cmp(&b.count).then_with(|| b.name.cmp(&a.name)))
            .map(|t| t.name.clone())
    };
    let camera = busiest(TypeRole::Image).map(|image| CameraRole {
        camera_info: camera_info_for(topics, &image),
        image,
    });
    Roles {
        lidar: busiest(TypeRole::Lidar),
        camera,
        gnss: busiest(TypeRole::Gnss),
        odometry: busiest(TypeRole::Odometry),
        imu: busiest(TypeRole::Imu),
        tf: topics
            .iter()
            .filter(|t| TypeRole::of(&t.message_type) == Some(TypeRole::Tf))
            .map(|t| t.name.clone())
            .collect(),
    }
}

/// The camera-info topic in the namespace of the image topic `image`.
fn camera_info_for(topics: &[TopicSummary], image: &str) -> Option<String> {
    let ns = camera_namespace(image);
    topics
        .iter()
        .filter(|t| TypeRole::of(&t.message_type) == Some(TypeRole::CameraInfo))
        .find(|t| camera_namespace(&t.name) == ns)
        .map(|t| t.name.clone())
}

/// `/cam/image_raw/compressed` and `/cam/camera_info` both give `/cam`.
fn camera_namespace(topic: &str) -> &str {
    let mut t = topic.trim_end_matches('/');
    for suffix in ["/compressed", "/theora", "/camera_info"] {
        t = t.strip_suffix(suffix).unwrap_or(t);
    }
    if let Some((ns, last)) = t.rsplit_once('/')
        && last.starts_with("image")
    {
        return ns;
    }
    t
}

fn health_warnings(
    topics: &[TopicSummary],
    roles: &Roles,
    gnss_messages: u64,
    gnss_fixes: u64,
    params: SummaryParams,
) -> Vec<Warning> {
    let mut out = Vec::new();
    for t in topics {
        if let (Some(median), Some(max)) = (t.median_period_s, t.max_gap_s)
            && t.count >= 3
            && median > 0.0
            && max > params.gap_factor * median
        {
            out.push(Warning::new(
                "topic_gap",
                format!(
                    "{}: a gap of {max:.3} s, over {}× the median period of {median:.3} s",
                    t.name, params.gap_factor
                ),
            ));
        }
        // A sweep is stamped at its start or its end, so a lidar's skew may reach one period.
        let allowed_skew_ms = if TypeRole::of(&t.message_type) == Some(TypeRole::Lidar) {
            params.max_skew_ms + t.median_period_s.unwrap_or(0.0) * 1e3
        } else {
            params.max_skew_ms
        };
        if let Some(skew) = t.max_header_skew_ms
            && skew > allowed_skew_ms
        {
            out.push(Warning::new(
                "header_stamp_skew",
                format!(
                    "{}: header stamps differ from log times by up to {skew:.1} ms \
                     (over {allowed_skew_ms:.0} ms)",
                    t.name
                ),
            ));
        }
        if let Some(c) = &t.cloud {
            if !c.has_ring {
                out.push(Warning::new(
                    "cloud_without_ring",
                    format!(
                        "{}: point clouds carry no ring field; rings are estimated from geometry",
                        t.name
                    ),
                ));
            }
            if !c.has_time {
                out.push(Warning::new(
                    "cloud_without_time",
                    format!(
                        "{}: point clouds carry no per-point time; deskew estimates it from azimuth",
                        t.name
                    ),
                ));
            }
        }
        if !t.decodable {
            out.push(Warning::new(
                "unknown_type",
                format!(
                    "{}: type {} is not decoded by roadtruth (no decoder, or a definition that differs from \
                     the decoder's); its messages are skipped",
                    t.name, t.message_type
                ),
            ));
        }
    }
    if roles.lidar.is_none() {
        out.push(Warning::new(
            "missing_lidar",
            "no point cloud or Velodyne packet topic",
        ));
    }
    match &roles.camera {
        None => out.push(Warning::new(
            "missing_camera",
            "no Image or CompressedImage topic",
        )),
        Some(CameraRole {
            image,
            camera_info: None,
        }) => out.push(Warning::new(
            "missing_camera_info",
            format!("no CameraInfo topic beside the camera {image}"),
        )),
        Some(_) => {}
    }
    if roles.tf.is_empty() {
        out.push(Warning::new(
            "missing_tf",
            "no /tf or /tf_static: the lidar-to-camera transform must come from elsewhere",
        ));
    }
    match (&roles.gnss, gnss_fixes) {
        (None, _) => out.push(Warning::new(
            "missing_gnss",
            "no NavSatFix topic: frames cannot be placed on the map",
        )),
        (Some(topic), 0) => out.push(Warning::new(
            "no_gnss_fix",
            format!("{topic}: none of {gnss_messages} NavSatFix messages has a valid fix"),
        )),
        _ => {}
    }
    out
}

/// Seconds from `start_ns` to `end_ns`, divided rather than multiplied by 1e-9 so that a
/// whole number of milliseconds comes out as the decimal it is (29.99, not 29.990000000000002).
fn seconds_between(start_ns: i64, end_ns: i64) -> f64 {
    (end_ns - start_ns) as f64 / 1e9
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_duration_of_whole_milliseconds_prints_as_its_decimal() {
        assert_eq!(seconds_between(0, 29_990_000_000).to_string(), "29.99");
        assert_eq!(seconds_between(5, 1_000_000_005).to_string(), "1");
    }

    #[test]
    fn camera_info_pairs_with_its_image_topic() {
        assert_eq!(
            camera_namespace("/kitti/camera_color_left/image_raw/compressed"),
            "/kitti/camera_color_left"
        );
        assert_eq!(
            camera_namespace("/kitti/camera_color_left/camera_info"),
            "/kitti/camera_color_left"
        );
        assert_eq!(camera_namespace("/front/image_rect_color"), "/front");
    }

    #[test]
    fn type_names_classify_in_both_ros_spellings() {
        assert_eq!(
            TypeRole::of("sensor_msgs/PointCloud2"),
            Some(TypeRole::Lidar)
        );
        assert_eq!(
            TypeRole::of("sensor_msgs/msg/PointCloud2"),
            Some(TypeRole::Lidar)
        );
        assert_eq!(
            TypeRole::of("velodyne_msgs/msg/VelodyneScan"),
            Some(TypeRole::Lidar)
        );
        assert_eq!(TypeRole::of("tf2_msgs/msg/TFMessage"), Some(TypeRole::Tf));
        assert_eq!(TypeRole::of("my_msgs/msg/Thing"), None);
    }
}
