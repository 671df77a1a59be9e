//! ROS message definitions as recordings carry them (ROS1 connection `message_definition`,
//! MCAP `ros1msg` / `ros2msg` schemas), and the check that a carried definition matches the
//! layout our decoders assume.
//!
//! A definition is the main type's fields, then for each nested type a line of `=` and a
//! `MSG: pkg/Type` line followed by its fields. Comments (`#`), constants (`int8 X=1`) and
//! ROS2 default values are recognised; constants take no wire space and are left out.

use super::Kind;

/// How a field repeats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArrayKind {
    /// One value.
    Scalar,
    /// `T[]`: a counted sequence.
    Dynamic,
    /// `T[N]`: exactly N values, no count on the wire.
    Fixed(usize),
    /// `T[<=N]`: a counted sequence of at most N values.
    Bounded(usize),
}

/// One field of a message definition.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldDef {
    pub name: String,
    /// The element type as written (`float64`, `Header`, `geometry_msgs/Point`, `string`).
    pub type_name: String,
    pub array: ArrayKind,
}

/// The fields of one type of a definition.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MessageDef {
    /// `pkg/Type` as the `MSG:` line names it (the main type gets the name it was given).
    pub type_name: String,
    pub fields: Vec<FieldDef>,
}

/// Parses a definition; the first section is `main_type`. Errors name the line (1-based).
pub fn parse(main_type: &str, text: &str) -> Result<Vec<MessageDef>, String> {
    let mut defs = vec![MessageDef {
        type_name: main_type.to_owned(),
        fields: Vec::new(),
    }];
    for (i, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.starts_with("==") && line.chars().all(|c| c == '=') {
            defs.push(MessageDef {
                type_name: String::new(),
                fields: Vec::new(),
            });
            continue;
        }
        if let Some(name) = line.strip_prefix("MSG:") {
            let last = defs.last_mut().ok_or("no section")?;
            name.trim().clone_into(&mut last.type_name);
            continue;
        }
        let Some(field) = parse_line(line).map_err(|e| format!("line {}: {e}", i + 1))? else {
            continue;
        };
        defs.last_mut().ok_or("no section")?.fields.push(field);
    }
    Ok(defs)
}

/// One line: `None` for blank lines, comments and constants.
fn parse_line(line: &str) -> Result<Option<FieldDef>, String> {
    let mut tokens = line.split_whitespace();
    let Some(type_token) = tokens.next() else {
        return Ok(None);
    };
    if type_token.starts_with('#') {
        return Ok(None);
    }
    let Some(name_token) = tokens.next() else {
        return Err(format!("{line:?} has a type but no field name"));
    };
    // `int8 X=1`, `int8 X = 1`: a constant. Its value may hold `#`, so it is checked before
    // comments are cut.
    if name_token.contains('=') || tokens.next().is_some_and(|t| t.starts_with('=')) {
        return Ok(None);
    }
    let name = name_token.split('#').next().unwrap_or_default();
    if name.is_empty() {
        return Err(format!("{line:?} has a type but no field name"));
    }
    let (base, array) = split_array(type_token)?;
    // `string<=N` is a bounded string: the same wire layout as `string`.
    let base = base.split("<=").next().unwrap_or(base);
    Ok(Some(FieldDef {
        name: name.to_owned(),
        type_name: base.to_owned(),
        array,
    }))
}

fn split_array(type_token: &str) -> Result<(&str, ArrayKind), String> {
    let Some(stripped) = type_token.strip_suffix(']') else {
        return Ok((type_token, ArrayKind::Scalar));
    };
    let open = stripped
        .rfind('[')
        .ok_or_else(|| format!("type {type_token:?} has ']' without '['"))?;
    let (base, inner) = (&stripped[..open], &stripped[open + 1..]);
    let number = |s: &str| {
        s.trim()
            .parse::<usize>()
            .map_err(|_| format!("type {type_token:?} has array size {s:?}, not a number"))
    };
    let kind = if inner.is_empty() {
        ArrayKind::Dynamic
    } else if let Some(bound) = inner.strip_prefix("<=") {
        ArrayKind::Bounded(number(bound)?)
    } else {
        ArrayKind::Fixed(number(inner)?)
    };
    Ok((base, kind))
}

/// The layouts our decoders assume (ROS2 spelling; comparisons ignore the case of names and
/// the package of nested types).
const EXPECTED: &[(&str, &str)] = &[
    (
        "PointCloud2",
        "Header header\nuint32 height\nuint32 width\nPointField[] fields\nbool is_bigendian\n\
         uint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense",
    ),
    (
        "PointField",
        "string name\nuint32 offset\nuint8 datatype\nuint32 count",
    ),
    (
        "Image",
        "Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\n\
         uint32 step\nuint8[] data",
    ),
    (
        "CompressedImage",
        "Header header\nstring format\nuint8[] data",
    ),
    (
        "CameraInfo",
        "Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\n\
         float64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\n\
         RegionOfInterest roi",
    ),
    (
        "NavSatFix",
        "Header header\nNavSatStatus status\nfloat64 latitude\nfloat64 longitude\n\
         float64 altitude\nfloat64[9] position_covariance\nuint8 position_covariance_type",
    ),
    ("NavSatStatus", "int8 status\nuint16 service"),
    (
        "Odometry",
        "Header header\nstring child_frame_id\nPoseWithCovariance pose\nTwistWithCovariance twist",
    ),
    ("TFMessage", "TransformStamped[] transforms"),
    (
        "TransformStamped",
        "Header header\nstring child_frame_id\nTransform transform",
    ),
    (
        "Imu",
        "Header header\nQuaternion orientation\nfloat64[9] orientation_covariance\n\
         Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\n\
         Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance",
    ),
    ("VelodyneScan", "Header header\nVelodynePacket[] packets"),
    ("VelodynePacket", "time stamp\nuint8[1206] data"),
];

/// The type's own name without package (`sensor_msgs/msg/PointField` → `PointField`), with
/// `time`/`duration` spelled as in ROS2 and `byte`/`char` as the `uint8` they are on the wire.
fn normalise_type(t: &str) -> String {
    let short = t.rsplit('/').next().unwrap_or(t);
    match short {
        "time" => "Time".into(),
        "duration" => "Duration".into(),
        "byte" | "char" | "octet" => "uint8".into(),
        other => other.to_owned(),
    }
}

fn same_array(a: ArrayKind, b: ArrayKind) -> bool {
    use ArrayKind::{Bounded, Dynamic};
    a == b || matches!((a, b), (Dynamic | Bounded(_), Dynamic | Bounded(_)))
}

fn expected_fields(short_type: &str) -> Option<Vec<FieldDef>> {
    let (_, text) = EXPECTED.iter().find(|(t, _)| *t == short_type)?;
    parse(short_type, text)
        .ok()
        .and_then(|mut d| d.pop())
        .map(|d| d.fields)
}

/// Checks that the definition a recording carries for `message_type` lays out the main type
/// (and the nested types whose layout the decoder relies on) as our decoder reads it. Types we
/// do not decode pass. The error names the first field that differs.
pub fn check_known(message_type: &str, definition: &str) -> Result<(), String> {
    if Kind::from_type_name(message_type).is_none() {
        return Ok(());
    }
    let defs = parse(message_type, definition)?;
    for def in &defs {
        let short = normalise_type(&def.type_name);
        let Some(expected) = expected_fields(&short) else {
            continue;
        };
        compare(&def.type_name, &def.fields, &expected)?;
    }
    Ok(())
}

fn compare(type_name: &str, got: &[FieldDef], expected: &[FieldDef]) -> Result<(), String> {
    for (i, want) in expected.iter().enumerate() {
        let Some(have) = got.get(i) else {
            return Err(format!(
                "{type_name}: the definition ends before field {} `{} {}` that the decoder reads",
                i + 1,
                want.type_name,
                want.name
            ));
        };
        let names_match = have.name.eq_ignore_ascii_case(&want.name);
        let types_match = normalise_type(&have.type_name) == normalise_type(&want.type_name)
            && same_array(have.array, want.array);
        if !names_match || !types_match {
            return Err(format!(
                "{type_name}: field {} is `{}{} {}`, the decoder expects `{}{} {}`",
                i + 1,
                have.type_name,
                array_suffix(have.array),
                have.name,
                want.type_name,
                array_suffix(want.array),
                want.name
            ));
        }
    }
    if let Some(extra) = got.get(expected.len()) {
        return Err(format!(
            "{type_name}: unexpected field {} `{} {}` after the ones the decoder reads",
            expected.len() + 1,
            extra.type_name,
            extra.name
        ));
    }
    Ok(())
}

fn array_suffix(a: ArrayKind) -> String {
    match a {
        ArrayKind::Scalar => String::new(),
        ArrayKind::Dynamic => "[]".into(),
        ArrayKind::Fixed(n) => format!("[{n}]"),
        ArrayKind::Bounded(n) => format!("[<={n}]"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `sensor_msgs/PointCloud2` as a ROS1 bag carries it (comments shortened).
    const ROS1_POINT_CLOUD2: &str = "\
# This message holds a collection of N-dimensional points
Header header

# 2D structure of the point cloud. If the cloud is unordered, height is
# 1 and width is the length of the point cloud.
uint32 height
uint32 width

# Describes the channels and their layout in the binary data blob.
PointField[] fields

bool    is_bigendian # Is this data bigendian?
uint32  point_step   # Length of a point in bytes
uint32  row_step     # Length of a row in bytes
uint8[] data         # Actual point data, size is (row_step*height)

bool is_dense        # True if there are no invalid points

================================================================================
MSG: std_msgs/Header
uint32 seq
time stamp
string frame_id

================================================================================
MSG: sensor_msgs/PointField
uint8 INT8    = 1
uint8 UINT8   = 2
uint8 FLOAT32 = 7
uint8 FLOAT64 = 8

string name      # Name of field
uint32 offset    # Offset from start of point struct
uint8  datatype  # Datatype enumeration, see above
uint32 count     # How many elements in the field
";

    /// `sensor_msgs/msg/CameraInfo` as an MCAP `ros2msg` schema carries it (abridged comments).
    const ROS2_CAMERA_INFO: &str = "\
std_msgs/Header header # Header timestamp should be acquisition time of image
uint32 height
uint32 width
string distortion_model
float64[] d
float64[9]  k # 3x3 row-major matrix
float64[9]  r # 3x3 row-major matrix
float64[12] p # 3x4 row-major matrix
uint32 binning_x
uint32 binning_y
RegionOfInterest roi

================================================================================
MSG: sensor_msgs/RegionOfInterest
uint32 x_offset  #
uint32 y_offset  #
uint32 height    #
uint32 width     #
bool do_rectify

================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
";

    #[test]
    fn a_ros1_point_cloud2_definition_parses_with_its_nested_types() {
        let defs = parse("sensor_msgs/PointCloud2", ROS1_POINT_CLOUD2).expect("parses");
        let names: Vec<&str> = defs.iter().map(|d| d.type_name.as_str()).collect();
        assert_eq!(
            names,
            [
                "sensor_msgs/PointCloud2",
                "std_msgs/Header",
                "sensor_msgs/PointField"
            ]
        );
        assert_eq!(defs[0].fields.len(), 9);
        assert_eq!(defs[0].fields[7].array, ArrayKind::Dynamic);
        // The four constants take no field.
        assert_eq!(defs[2].fields.len(), 4);
        assert!(check_known("sensor_msgs/PointCloud2", ROS1_POINT_CLOUD2).is_ok());
    }

    #[test]
    fn ros2_camera_info_with_lowercase_matrices_matches() {
        let defs = parse("sensor_msgs/msg/CameraInfo", ROS2_CAMERA_INFO).expect("parses");
        assert_eq!(defs[0].fields[5].array, ArrayKind::Fixed(9));
        assert_eq!(
            check_known("sensor_msgs/msg/CameraInfo", ROS2_CAMERA_INFO),
            Ok(())
        );
    }

    #[test]
    fn a_point_cloud2_without_row_step_is_refused_naming_the_field() {
        let broken = ROS1_POINT_CLOUD2.replace("uint32  row_step ", "# removed ");
        let err = check_known("sensor_msgs/PointCloud2", &broken).expect_err("refused");
        assert!(err.contains("row_step"), "{err}");
    }

    #[test]
    fn a_point_cloud2_with_swapped_fields_is_refused() {
        let swapped =
            ROS1_POINT_CLOUD2.replace("uint32 height\nuint32 width", "uint32 width\nuint32 height");
        let err = check_known("sensor_msgs/PointCloud2", &swapped).expect_err("refused");
        assert!(err.contains("field 2 is `uint32 width`"), "{err}");
    }

    #[test]
    fn bounded_arrays_strings_defaults_and_constants_parse() {
        let text = "string<=10 name \"x\"\nint32[<=4] values [1, 2]\nint8 A = 3\nstring B=\"#\"\n";
        let defs = parse("pkg/msg/T", text).expect("parses");
        assert_eq!(
            defs[0].fields,
            vec![
                FieldDef {
                    name: "name".into(),
                    type_name: "string".into(),
                    array: ArrayKind::Scalar
                },
                FieldDef {
                    name: "values".into(),
                    type_name: "int32".into(),
                    array: ArrayKind::Bounded(4)
                },
            ]
        );
    }

    #[test]
    fn the_velodyne_packet_must_be_a_fixed_1206_byte_array() {
        let def = "std_msgs/Header header\nVelodynePacket[] packets\n=====\n\
                   MSG: velodyne_msgs/VelodynePacket\nbuiltin_interfaces/Time stamp\nuint8[] data\n";
        let err = check_known("velodyne_msgs/msg/VelodyneScan", def).expect_err("refused");
        assert!(err.contains("uint8[1206] data"), "{err}");
    }
}
