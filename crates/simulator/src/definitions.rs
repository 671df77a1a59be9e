//! The message definitions the simulator writes into its recordings (ROS1 connection headers
//! and MCAP `ros2msg` schemas), so independent readers (rosbags, mcap-ros2-support) can
//! decode every message without a ROS installation.

/// The message types the simulator writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MsgKind {
    PointCloud2,
    Image,
    CameraInfo,
    NavSatFix,
    Imu,
    Odometry,
    TfMessage,
}

impl MsgKind {
    /// `pkg/Type` (ROS1).
    #[must_use]
    pub const fn ros1_name(self) -> &'static str {
        match self {
            Self::PointCloud2 => "sensor_msgs/PointCloud2",
            Self::Image => "sensor_msgs/Image",
            Self::CameraInfo => "sensor_msgs/CameraInfo",
            Self::NavSatFix => "sensor_msgs/NavSatFix",
            Self::Imu => "sensor_msgs/Imu",
            Self::Odometry => "nav_msgs/Odometry",
            Self::TfMessage => "tf2_msgs/TFMessage",
        }
    }

    /// `pkg/msg/Type` (ROS2).
    #[must_use]
    pub fn ros2_name(self) -> String {
        let (pkg, name) = self.ros1_name().split_once('/').unwrap_or(("", ""));
        format!("{pkg}/msg/{name}")
    }

    /// The ROS1 MD5 sum of the definition (from the ROS distribution; the definitions below
    /// are the same types, with comments left out).
    #[must_use]
    pub const fn ros1_md5(self) -> &'static str {
        match self {
            Self::PointCloud2 => "1158d486dd51d683ce2f1be655c3c181",
            Self::Image => "060021388200f6f0f447d0fcd9c64743",
            Self::CameraInfo => "c9a58c1b0b154e0e6da7578cb991d214",
            Self::NavSatFix => "2d3a8cd499b9b4a0249fb98fd05cfa48",
            Self::Imu => "6a62c6daae103f4ff57a132d6f95cec2",
            Self::Odometry => "cd5e73d190d741a2f92e81eda573aca7",
            Self::TfMessage => "94810edda583a504dfda3829e70d7eec",
        }
    }

    /// The full definition text (main type, then each nested type after a `MSG:` line).
    #[must_use]
    pub fn definition(self, ros2: bool) -> String {
        let (main, deps): (&str, &[&str]) = match self {
            Self::PointCloud2 => (
                "std_msgs/Header header\nuint32 height\nuint32 width\nsensor_msgs/PointField[] fields\nbool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense\n",
                &["std_msgs/Header", "sensor_msgs/PointField"],
            ),
            Self::Image => (
                "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n",
                &["std_msgs/Header"],
            ),
            Self::CameraInfo => (
                if ros2 {
                    "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\nsensor_msgs/RegionOfInterest roi\n"
                } else {
                    "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] D\nfloat64[9] K\nfloat64[9] R\nfloat64[12] P\nuint32 binning_x\nuint32 binning_y\nsensor_msgs/RegionOfInterest roi\n"
                },
                &["std_msgs/Header", "sensor_msgs/RegionOfInterest"],
            ),
            Self::NavSatFix => (
                "std_msgs/Header header\nsensor_msgs/NavSatStatus status\nfloat64 latitude\nfloat64 longitude\nfloat64 altitude\nfloat64[9] position_covariance\nuint8 COVARIANCE_TYPE_UNKNOWN=0\nuint8 COVARIANCE_TYPE_APPROXIMATED=1\nuint8 COVARIANCE_TYPE_DIAGONAL_KNOWN=2\nuint8 COVARIANCE_TYPE_KNOWN=3\nuint8 position_covariance_type\n",
                &["std_msgs/Header", "sensor_msgs/NavSatStatus"],
            ),
            Self::Imu => (
                "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\ngeometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\ngeometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance\n",
                &[
                    "std_msgs/Header",
                    "geometry_msgs/Quaternion",
                    "geometry_msgs/Vector3",
                ],
            ),
            Self::Odometry => (
                "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
                &[
                    "std_msgs/Header",
                    "geometry_msgs/PoseWithCovariance",
                    "geometry_msgs/Pose",
                    "geometry_msgs/Point",
                    "geometry_msgs/Quaternion",
                    "geometry_msgs/TwistWithCovariance",
                    "geometry_msgs/Twist",
                    "geometry_msgs/Vector3",
                ],
            ),
            Self::TfMessage => (
                "geometry_msgs/TransformStamped[] transforms\n",
                &[
                    "geometry_msgs/TransformStamped",
                    "std_msgs/Header",
                    "geometry_msgs/Transform",
                    "geometry_msgs/Vector3",
                    "geometry_msgs/Quaternion",
                ],
            ),
        };
        let mut text = main.to_owned();
        let mut all: Vec<&str> = deps.to_vec();
        if ros2 {
            all.push("builtin_interfaces/Time");
        }
        for dep in all {
            text.push_str("================================================================================\nMSG: ");
            text.push_str(dep);
            text.push('\n');
            text.push_str(nested(dep, ros2));
        }
        text
    }
}

fn nested(name: &str, ros2: bool) -> &'static str {
    match name {
        "std_msgs/Header" if ros2 => "builtin_interfaces/Time stamp\nstring frame_id\n",
        "std_msgs/Header" => "uint32 seq\ntime stamp\nstring frame_id\n",
        "builtin_interfaces/Time" => "int32 sec\nuint32 nanosec\n",
        "sensor_msgs/PointField" => {
            "uint8 INT8=1\nuint8 UINT8=2\nuint8 INT16=3\nuint8 UINT16=4\nuint8 INT32=5\nuint8 UINT32=6\nuint8 FLOAT32=7\nuint8 FLOAT64=8\nstring name\nuint32 offset\nuint8 datatype\nuint32 count\n"
        }
        "sensor_msgs/RegionOfInterest" => {
            "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n"
        }
        "sensor_msgs/NavSatStatus" => {
            "int8 STATUS_NO_FIX=-1\nint8 STATUS_FIX=0\nint8 STATUS_SBAS_FIX=1\nint8 STATUS_GBAS_FIX=2\nint8 status\nuint16 SERVICE_GPS=1\nuint16 SERVICE_GLONASS=2\nuint16 SERVICE_COMPASS=4\nuint16 SERVICE_GALILEO=8\nuint16 service\n"
        }
        "geometry_msgs/Quaternion" => "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n",
        "geometry_msgs/Vector3" | "geometry_msgs/Point" => "float64 x\nfloat64 y\nfloat64 z\n",
        "geometry_msgs/PoseWithCovariance" => "geometry_msgs/Pose pose\nfloat64[36] covariance\n",
        "geometry_msgs/Pose" => {
            "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n"
        }
        "geometry_msgs/TwistWithCovariance" => {
            "geometry_msgs/Twist twist\nfloat64[36] covariance\n"
        }
        "geometry_msgs/Twist" => "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
        "geometry_msgs/TransformStamped" => {
            "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n"
        }
        "geometry_msgs/Transform" => {
            "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n"
        }
        _ => "",
    }
}
