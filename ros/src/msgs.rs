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
}
