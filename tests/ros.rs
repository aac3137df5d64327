//! The ROS 1 path against a real master (`rosmaster --core` from Debian, installed by
//! `scripts/ros-install.sh`) on loopback: our hand-written client talks to rospy both
//! ways with the MD5 sums genpy computes, and the closed loop
//! (`scripts/ros-closed-loop.sh`: master, drive node, lab node) stops the vehicle within
//! 0.2 s of stale poses. Without rosmaster the tests skip, loudly; CI installs it and
//! sets OGR_REQUIRE_ROS=1, which makes a missing master a failure.

use ogr_ros::msgs::{AckermannDriveStamped, PoseStamped, RosMessage, StringMsg, Twist};
use ogr_ros::node::Node;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const PY: &str = "/usr/bin/python3";

fn ros_available() -> bool {
    let ok = Command::new("rosmaster")
        .arg("--help")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok()
        && Command::new(PY)
            .args(["-c", "import rospy, geometry_msgs.msg"])
            .status()
            .is_ok_and(|s| s.success());
    if !ok {
        assert!(
            std::env::var_os("OGR_REQUIRE_ROS").is_none(),
            "OGR_REQUIRE_ROS is set but rosmaster / rospy are missing (scripts/ros-install.sh)"
        );
        eprintln!("SKIPPED: no rosmaster / rospy (run scripts/ros-install.sh)");
    }
    ok
}

struct Master {
    child: Child,
    uri: String,
    _home: tempfile::TempDir,
}

impl Drop for Master {
    fn drop(&mut self) {
        self.child.kill().ok();
        self.child.wait().ok();
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A real master on a free loopback port, answering.
fn master() -> Master {
    let port = free_port();
    let home = tempfile::tempdir().unwrap();
    let child = Command::new("rosmaster")
        .args(["--core", "-p", &port.to_string()])
        .env("ROS_IP", "127.0.0.1")
        .env("ROS_HOME", home.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start rosmaster");
    let uri = format!("http://127.0.0.1:{port}/");
    let m = Master {
        child,
        uri,
        _home: home,
    };
    let deadline = Instant::now() + Duration::from_secs(30);
    while ogr_ros::xmlrpc::call(
        &m.uri,
        "getPid",
        &[ogr_ros::xmlrpc::Value::Str("/t".into())],
    )
    .is_err()
    {
        assert!(
            Instant::now() < deadline,
            "rosmaster did not answer within 30 s"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    m
}

const ROSPY_PEER: &str = r#"
import sys, rospy
from geometry_msgs.msg import PoseStamped, Twist
from std_msgs.msg import String
print("md5", PoseStamped._md5sum, Twist._md5sum, String._md5sum, flush=True)
rospy.init_node("rospy_peer", disable_signals=True, disable_rosout=True)
twist = rospy.wait_for_message("/probe/cmd_vel", Twist, timeout=20)
print("twist", twist.linear.x, twist.angular.z, flush=True)
pub = rospy.Publisher("/probe/pose", PoseStamped, queue_size=10)
msg = PoseStamped()
msg.header.frame_id = "world"
msg.pose.position.x, msg.pose.position.y = 1.25, -3.5
msg.pose.orientation.z, msg.pose.orientation.w = 0.0, 1.0
for _ in range(200):
    pub.publish(msg)
    rospy.sleep(0.05)
"#;

#[test]
fn our_client_and_rospy_talk_both_ways_with_genpy_md5_sums() {
    if !ros_available() {
        return;
    }
    let m = master();
    let node = Node::new("/ogr_probe", &m.uri, "127.0.0.1").unwrap();
    let cmd = node.advertise::<Twist>("/probe/cmd_vel").unwrap();
    let got: Arc<Mutex<Option<PoseStamped>>> = Arc::default();
    let sink = got.clone();
    node.subscribe::<PoseStamped, _>("/probe/pose", move |p, _| {
        *sink.lock().unwrap() = Some(p);
    })
    .unwrap();
    let home = tempfile::tempdir().unwrap();
    let mut peer = Command::new(PY)
        .args(["-c", ROSPY_PEER])
        .env("ROS_MASTER_URI", &m.uri)
        .env("ROS_IP", "127.0.0.1")
        .env("ROS_HOME", home.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let twist = Twist {
        linear: [0.75, 0.0, 0.0],
        angular: [0.0, 0.0, -0.25],
    };
    let deadline = Instant::now() + Duration::from_secs(40);
    while got.lock().unwrap().is_none() {
        assert!(Instant::now() < deadline, "no pose from rospy within 40 s");
        cmd.publish(&twist);
        std::thread::sleep(Duration::from_millis(20));
    }
    peer.kill().ok();
    let out = peer.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let md5 = text
        .lines()
        .find_map(|l| l.strip_prefix("md5 "))
        .expect("md5 line");
    assert_eq!(
        md5,
        format!("{} {} {}", PoseStamped::MD5, Twist::MD5, StringMsg::MD5)
    );
    assert!(
        text.contains("twist 0.75 -0.25"),
        "rospy read our Twist: {text}"
    );
    let p = got.lock().unwrap().clone().unwrap();
    assert_eq!(p.position, [1.25, -3.5, 0.0]);
    assert_eq!(p.header.frame_id, "world");
    node.shutdown();
}

/// A seeded paper-sized PPO checkpoint for the overtaking scenario.
fn checkpoint(dir: &Path) {
    let n = ogr_sim::Env::new(ogr_sim::Scenario::Overtaking, Default::default())
        .unwrap()
        .observation_len();
    ogr_policy::Ppo::new(ogr_policy::PpoConfig::paper(), n, &ogr_sim::ACTION_DIMS, 5)
        .unwrap()
        .save(dir)
        .unwrap();
}

#[test]
fn the_closed_loop_stops_the_vehicle_within_0_2_s_of_stale_poses() {
    stale_poses_stop_the_vehicle("twist");
}

#[test]
fn with_ackermann_commands_the_closed_loop_drives_and_stops_on_stale_poses() {
    stale_poses_stop_the_vehicle("ackermann");
}

/// ROS's own MD5 rule (genpy) over our definition of a message Debian does not ship.
#[test]
fn the_ackermann_message_has_the_md5_sum_genpy_computes_for_its_definition() {
    if !ros_available() {
        return;
    }
    let script = format!(
        "import genpy.dynamic as d\nt = {:?}\nprint(d.generate_dynamic(t, {:?})[t]._md5sum)",
        AckermannDriveStamped::TYPE,
        AckermannDriveStamped::DEFINITION
    );
    let out = Command::new(PY).args(["-c", &script]).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(text.trim(), AckermannDriveStamped::MD5);
}

/// Two low-density episodes through a real master with `command` messages; all poses
/// stop 1.5 s into the first: the zero command must follow within 0.2 s, and the second
/// episode is driven to its end.
fn stale_poses_stop_the_vehicle(command: &str) {
    if !ros_available() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let ckpt = tmp.path().join("ckpt");
    checkpoint(&ckpt);
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/ros-closed-loop.sh");
    let out = Command::new("bash")
        .arg(&script)
        .arg(&ckpt)
        .args([
            "--episodes",
            "2",
            "--density",
            "low",
            "--speedup",
            "4",
            "--freeze-after",
            "1.5",
            "--command",
            command,
        ])
        .env("OGR_BIN", env!("CARGO_BIN_EXE_ogr"))
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("{text}");
    assert!(out.status.success(), "{text}");
    let after: f64 = text
        .lines()
        .find_map(|l| l.split("zero command received ").nth(1))
        .and_then(|r| r.split(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no stop line: {text}"));
    assert!(
        after <= 0.2,
        "the zero command came {after} s after the last pose"
    );
    assert!(
        text.contains("safety stop: stale poses of the ego"),
        "{text}"
    );
    // The second episode is driven to its end through the master.
    assert!(
        text.contains("| low (ROS) |") && text.contains("| 2 |"),
        "{text}"
    );
    assert!(text.contains("pose-to-command latency over"), "{text}");
}

#[test]
fn a_lost_rigid_body_near_the_ego_stops_the_vehicle_within_0_2_s() {
    if !ros_available() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let ckpt = tmp.path().join("ckpt");
    checkpoint(&ckpt);
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/ros-closed-loop.sh");
    // Every vehicle of the road counts as near (radius 1 km): the nearest one goes silent
    // while the ego's poses keep coming.
    let out = Command::new("bash")
        .arg(&script)
        .arg(&ckpt)
        .args(["--episodes", "1", "--density", "low", "--speedup", "4"])
        .args([
            "--freeze-after",
            "1.5",
            "--freeze-nearest",
            "--lost-radius",
            "1000",
        ])
        .env("OGR_BIN", env!("CARGO_BIN_EXE_ogr"))
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("{text}");
    assert!(out.status.success(), "{text}");
    assert!(
        text.contains("safety stop: lost rigid body /mocap/car"),
        "{text}"
    );
    assert!(!text.contains("stale poses of the ego"), "{text}");
    let after: f64 = text
        .lines()
        .find_map(|l| l.split("zero command received ").nth(1))
        .and_then(|r| r.split(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no stop line: {text}"));
    assert!(
        after <= 0.2,
        "the zero command came {after} s after the body's last pose"
    );
}
