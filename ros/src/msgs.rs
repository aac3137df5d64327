//! The ROS 1 messages the nodes speak, serialised by hand (little-endian, strings and
//! arrays length-prefixed by a `uint32`), with the type names, MD5 sums and definitions
//! ROS checks when two nodes connect. `tests/ros_master.rs` checks the sums against the
//! `genpy` modules Debian ships.

/// A ROS message: its type, checksum, definition and wire form.
pub trait RosMessage: Sized + Send + 'static {
    /// `package/Name`.
    const TYPE: &'static str;
    /// The MD5 sum ROS computes over the definition.
    const MD5: &'static str;
    /// The full definition text (dependencies after `MSG:` separators).
    const DEFINITION: &'static str;
    /// Appends the wire form.
    fn encode(&self, out: &mut Vec<u8>);
    /// Reads the wire form; None when `bytes` is too short or malformed.
    fn decode(bytes: &[u8]) -> Option<Self>;
}

/// A little-endian reader over a message body.
struct Reader<'a>(&'a [u8]);

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> Option<[u8; N]> {
        let (head, rest) = self.0.split_at_checked(N)?;
        self.0 = rest;
        head.try_into().ok()
    }
    fn u32(&mut self) -> Option<u32> {
        self.take::<4>().map(u32::from_le_bytes)
    }
    fn f64(&mut self) -> Option<f64> {
        self.take::<8>().map(f64::from_le_bytes)
    }
    fn f32(&mut self) -> Option<f32> {
        self.take::<4>().map(f32::from_le_bytes)
    }
    fn string(&mut self) -> Option<String> {
        let n = self.u32()? as usize;
        let (s, rest) = self.0.split_at_checked(n)?;
        self.0 = rest;
        String::from_utf8(s.to_vec()).ok()
    }
}

fn put_string(out: &mut Vec<u8>, s: &str) {
    out.extend_from_slice(&(s.len() as u32).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
}

fn put_f64s(out: &mut Vec<u8>, v: &[f64]) {
    v.iter()
        .for_each(|x| out.extend_from_slice(&x.to_le_bytes()));
}

/// `std_msgs/Header`: sequence number, stamp (seconds, nanoseconds), frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Header {
    /// Sequence number.
    pub seq: u32,
    /// Stamp, whole seconds.
    pub secs: u32,
    /// Stamp, nanoseconds.
    pub nsecs: u32,
    /// Frame id.
    pub frame_id: String,
}

impl Header {
    /// The stamp in seconds.
    pub fn stamp(&self) -> f64 {
        f64::from(self.secs) + f64::from(self.nsecs) * 1e-9
    }

    /// A header stamped `t` seconds.
    pub fn at(seq: u32, t: f64, frame_id: &str) -> Header {
        let secs = t.max(0.0).floor();
        Header {
            seq,
            secs: secs as u32,
            nsecs: ((t - secs) * 1e9).round().min(999_999_999.0) as u32,
            frame_id: frame_id.into(),
        }
    }
}

/// `geometry_msgs/PoseStamped`: a header, a position and an orientation quaternion.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PoseStamped {
    /// Stamp and frame.
    pub header: Header,
    /// Position (x, y, z).
    pub position: [f64; 3],
    /// Orientation (x, y, z, w).
    pub orientation: [f64; 4],
}

impl PoseStamped {
    /// A planar pose: `(x, y)` and a yaw about +z.
    pub fn planar(header: Header, x: f64, y: f64, yaw: f64) -> PoseStamped {
        PoseStamped {
            header,
            position: [x, y, 0.0],
            orientation: [0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos()],
        }
    }

    /// The yaw (rotation about +z) of the orientation.
    pub fn yaw(&self) -> f64 {
        let [x, y, z, w] = self.orientation;
        (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
    }
}

impl RosMessage for PoseStamped {
    const TYPE: &'static str = "geometry_msgs/PoseStamped";
    const MD5: &'static str = "d3812c3cbc69362b77dc0b19b345f8f5";
    const DEFINITION: &'static str = "# A Pose with reference coordinate frame and timestamp\nHeader header\nPose pose\n\n================================================================================\nMSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n\n================================================================================\nMSG: geometry_msgs/Pose\nPoint position\nQuaternion orientation\n\n================================================================================\nMSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n\n================================================================================\nMSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n";

    fn encode(&self, out: &mut Vec<u8>) {
        let h = &self.header;
        for v in [h.seq, h.secs, h.nsecs] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        put_string(out, &h.frame_id);
        put_f64s(out, &self.position);
        put_f64s(out, &self.orientation);
    }

    fn decode(bytes: &[u8]) -> Option<Self> {
        let mut r = Reader(bytes);
        let header = Header {
            seq: r.u32()?,
            secs: r.u32()?,
            nsecs: r.u32()?,
            frame_id: r.string()?,
        };
        let position = [r.f64()?, r.f64()?, r.f64()?];
        let orientation = [r.f64()?, r.f64()?, r.f64()?, r.f64()?];
        Some(PoseStamped {
            header,
            position,
            orientation,
        })
    }
}

/// `geometry_msgs/Twist`: linear and angular velocity.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Twist {
    /// Linear velocity (x forward).
    pub linear: [f64; 3],
    /// Angular velocity (z: yaw rate).
    pub angular: [f64; 3],
}

impl RosMessage for Twist {
    const TYPE: &'static str = "geometry_msgs/Twist";
    const MD5: &'static str = "9f195f881246fdfa2798d1d3eebca84a";
    const DEFINITION: &'static str = "# This expresses velocity in free space broken into its linear and angular parts.\nVector3  linear\nVector3  angular\n\n================================================================================\nMSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n";

    fn encode(&self, out: &mut Vec<u8>) {
        put_f64s(out, &self.linear);
        put_f64s(out, &self.angular);
    }

    fn decode(bytes: &[u8]) -> Option<Self> {
        let mut r = Reader(bytes);
        Some(Twist {
            linear: [r.f64()?, r.f64()?, r.f64()?],
            angular: [r.f64()?, r.f64()?, r.f64()?],
        })
    }
}

/// `ackermann_msgs/AckermannDriveStamped`: a header and a steering angle with a speed
/// (the velocity command of car-like robots that take one: F1TENTH, MuSHR, VESC
/// drivers). The rates and `jerk` are sent as 0: "as fast as the car can".
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AckermannDriveStamped {
    /// Stamp, sequence number only (frame and time left empty: a command, not a
    /// measurement).
    pub seq: u32,
    /// Front-wheel steering angle (rad, left positive).
    pub steering_angle: f32,
    /// Steering angle velocity (rad/s; 0: as fast as possible).
    pub steering_angle_velocity: f32,
    /// Forward speed (m/s).
    pub speed: f32,
    /// Acceleration (m/s²; 0: as fast as possible).
    pub acceleration: f32,
    /// Jerk (m/s³; 0: as fast as possible).
    pub jerk: f32,
}

impl AckermannDriveStamped {
    /// The command of a car-like vehicle of `wheelbase` (m) that moves as `twist` says:
    /// the same speed, the steering angle of the same yaw rate (`atan(ω L / v)`; 0 when
    /// the speed is).
    pub fn from_twist(seq: u32, twist: &Twist, wheelbase: f64) -> AckermannDriveStamped {
        let (v, w) = (twist.linear[0], twist.angular[2]);
        let steering = if v.abs() > 1e-6 {
            (w * wheelbase / v).atan()
        } else {
            0.0
        };
        AckermannDriveStamped {
            seq,
            steering_angle: steering as f32,
            speed: v as f32,
            ..Default::default()
        }
    }

    /// The velocity command it amounts to for a vehicle of `wheelbase` (m): the speed,
    /// and the yaw rate `v tan δ / L`.
    pub fn to_twist(&self, wheelbase: f64) -> Twist {
        let v = f64::from(self.speed);
        Twist {
            linear: [v, 0.0, 0.0],
            angular: [
                0.0,
                0.0,
                v * f64::from(self.steering_angle).tan() / wheelbase,
            ],
        }
    }
}

impl RosMessage for AckermannDriveStamped {
    const TYPE: &'static str = "ackermann_msgs/AckermannDriveStamped";
    const MD5: &'static str = "1fd5d7f58889cefd44d29f6653240d0c";
    const DEFINITION: &'static str = "Header header\nAckermannDrive drive\n\n================================================================================\nMSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n\n================================================================================\nMSG: ackermann_msgs/AckermannDrive\nfloat32 steering_angle\nfloat32 steering_angle_velocity\nfloat32 speed\nfloat32 acceleration\nfloat32 jerk\n";

    fn encode(&self, out: &mut Vec<u8>) {
        for v in [self.seq, 0, 0] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        put_string(out, "");
        for v in [
            self.steering_angle,
            self.steering_angle_velocity,
            self.speed,
            self.acceleration,
            self.jerk,
        ] {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }

    fn decode(bytes: &[u8]) -> Option<Self> {
        let mut r = Reader(bytes);
        let seq = r.u32()?;
        let (_secs, _nsecs, _frame) = (r.u32()?, r.u32()?, r.string()?);
        Some(AckermannDriveStamped {
            seq,
            steering_angle: r.f32()?,
            steering_angle_velocity: r.f32()?,
            speed: r.f32()?,
            acceleration: r.f32()?,
            jerk: r.f32()?,
        })
    }
}

/// `std_msgs/String`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StringMsg(pub String);

impl RosMessage for StringMsg {
    const TYPE: &'static str = "std_msgs/String";
    const MD5: &'static str = "992ce8a1687cec8c8bd883ec73ca41d1";
    const DEFINITION: &'static str = "string data\n";

    fn encode(&self, out: &mut Vec<u8>) {
        put_string(out, &self.0);
    }

    fn decode(bytes: &[u8]) -> Option<Self> {
        Reader(bytes).string().map(StringMsg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_round_trip_and_short_input_is_refused() {
        let p = PoseStamped::planar(Header::at(3, 12.25, "world"), 1.5, -2.0, 0.7);
        let mut b = Vec::new();
        p.encode(&mut b);
        assert_eq!(b.len(), 12 + 4 + 5 + 56);
        let q = PoseStamped::decode(&b).unwrap();
        assert_eq!(q, p);
        assert!((q.yaw() - 0.7).abs() < 1e-12);
        assert!((q.header.stamp() - 12.25).abs() < 1e-9);
        assert!(PoseStamped::decode(&b[..b.len() - 1]).is_none());
        let t = Twist {
            linear: [1.0, 0.0, 0.0],
            angular: [0.0, 0.0, -0.5],
        };
        let mut b = Vec::new();
        t.encode(&mut b);
        assert_eq!(Twist::decode(&b), Some(t));
        let mut b = Vec::new();
        StringMsg("start 1".into()).encode(&mut b);
        assert_eq!(StringMsg::decode(&b).unwrap().0, "start 1");
        assert!(StringMsg::decode(&b[..5]).is_none());
    }

    #[test]
    fn an_ackermann_command_moves_as_the_twist_it_was_made_from() {
        let t = Twist {
            linear: [2.0, 0.0, 0.0],
            angular: [0.0, 0.0, 0.4],
        };
        let a = AckermannDriveStamped::from_twist(7, &t, 0.33);
        let mut b = Vec::new();
        a.encode(&mut b);
        assert_eq!(b.len(), 12 + 4 + 20);
        let back = AckermannDriveStamped::decode(&b).unwrap();
        assert_eq!(back, a);
        assert!(AckermannDriveStamped::decode(&b[..b.len() - 1]).is_none());
        let t2 = back.to_twist(0.33);
        assert!((t2.linear[0] - 2.0).abs() < 1e-6);
        assert!((t2.angular[2] - 0.4).abs() < 1e-5, "{t2:?}");
        // At a standstill there is no yaw rate to keep: wheels straight.
        let stop = AckermannDriveStamped::from_twist(8, &Twist::default(), 0.33);
        assert_eq!((stop.speed, stop.steering_angle), (0.0, 0.0));
    }
}
