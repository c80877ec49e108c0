//! Driving a real `bdg-inference` from a test: [`InferencePeer`] stands in for perception (it
//! publishes the clouds, or camera frames for `--perception`) and for the executor (an Idle
//! `ExecutorStatus` every 20 ms, counting a rejection for every grasp set it receives, as an
//! executor refusing them would); [`write_random_checkpoint`] writes the model it serves.
//!
//! The checkpoints are random-weight networks, not the trained model: a tiny network whose
//! joint normalisation is centred, 0.01 rad wide, on a given goal, so every sample lands within
//! a few hundredths of a radian of it. That makes the serving pipeline testable end to end —
//! cloud → encoder → DDIM → ranking → GraspSet → executor — without depending on training.

use std::fs::OpenOptions;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use bdg_inference::checkpoint::{self, TrainingRecord};
use bdg_inference::config::ModelConfig;
use bdg_inference::normalise::{Normalisation, MIN_JOINT_STD_RAD};
use bdg_inference::{GraspModel, TrainConfig};
use bdg_model::grasp::{analytic_grasp, ObjectGeometry};
use bdg_model::RobotModel;
use bdg_rt::executor::ExecutorConfig;
use bdg_sim::{SceneConfig, SimWorld};
use iceoryx2::node::Node;
use shm_schema::ports::{open_node, Ipc, Publisher, Subscriber};
use shm_schema::{
    source, CloudStatus, ExecutorState, ExecutorStatus, GraspSet, Header, ObjectCloud, ObjectTruth,
    RgbdFrame, ServiceNames, Zeroable, DOF,
};

use crate::binary;

/// Write a random-weight checkpoint centred on `centre_rad` as `dir/NAME.safetensors` (and its
/// JSON); returns the tensors' path.
pub fn write_random_checkpoint(dir: &Path, name: &str, centre_rad: &[f64; DOF]) -> PathBuf {
    let normalisation = Normalisation {
        cloud_centre_m: [0.45, 0.0, 0.125],
        cloud_scale_m: 0.3,
        joint_mean_rad: centre_rad.to_vec(),
        joint_std_rad: vec![MIN_JOINT_STD_RAD; DOF],
    };
    let model = GraspModel::new(
        &ModelConfig::tiny(),
        normalisation,
        11,
        &candle_core::Device::Cpu,
    )
    .expect("a tiny model");
    let record = TrainingRecord {
        preset: "test-random-weights".into(),
        train: TrainConfig::cpu(),
        seed: 11,
        step: 0,
        dataset_sha256: "none: random weights, normalisation centred on a given goal".into(),
        dataset_pairs: [0, 0],
        git_revision: "test".into(),
        train_loss: None,
        validation_loss: None,
        elapsed_s: 0.0,
    };
    let path = dir.join(format!("{name}.safetensors"));
    checkpoint::save(&model, &record, &path).expect("write the checkpoint");
    path
}

/// The analytic grasp (the scripted goal) of the default scene's box where it stands at the
/// start, with the default executor's rules: what `bdg demo --scripted` would send.
pub fn scripted_goal_of_default_scene() -> [f64; DOF] {
    let world = SimWorld::new(SceneConfig::default()).expect("the default scene builds");
    let mut truth = ObjectTruth::zeroed();
    world.fill_object_truth(&mut truth);
    let geometry = ObjectGeometry::from_object_truth(&truth).expect("a box");
    let model = RobotModel::own().expect("robot model");
    analytic_grasp(&model, &geometry, &ExecutorConfig::default().grasp_rules())
        .expect("the default box is graspable")
        .joints_rad
}

/// A grasp set as received, copied.
pub type ReceivedSet = Box<GraspSet>;

/// A real `bdg-inference` and the test's ports around it.
pub struct InferencePeer {
    names: ServiceNames,
    args: Vec<String>,
    child: Option<Child>,
    log: PathBuf,
    cloud_pub: Publisher<ObjectCloud>,
    /// Made on the first frame sent: a frame publisher preallocates ≈ 34 MB.
    frame_pub: Option<Publisher<RgbdFrame>>,
    status_pub: Publisher<ExecutorStatus>,
    set_sub: Subscriber<GraspSet>,
    cloud_sub: Subscriber<ObjectCloud>,
    // Declared last: the ports above are dropped before their node.
    node: Node<Ipc>,
    status: Box<ExecutorStatus>,
    last_status_at: Option<Instant>,
    cloud_seq: u64,
    frame_seq: u64,
    sets: Vec<ReceivedSet>,
    clouds: Vec<Header>,
}

impl InferencePeer {
    /// Ports under a prefix unique to `tag`, then `bdg-inference --prefix P` with `args`; its
    /// output goes to a log printed when the peer is dropped during a panic.
    pub fn start(tag: &str, args: &[&str]) -> InferencePeer {
        let prefix = crate::unique_prefix(tag);
        let names = ServiceNames::new(&prefix).expect("prefix");
        iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
        let node = open_node(&format!("bdg-test-{tag}")).expect("node");
        let log = std::env::temp_dir().join(format!("{prefix}.log"));
        let _ = std::fs::remove_file(&log);
        let mut status = Box::new(ExecutorStatus::zeroed());
        status.state = ExecutorState::Idle as u32;
        let mut peer = InferencePeer {
            cloud_pub: Publisher::for_topic(&node, &names).expect("cloud publisher"),
            frame_pub: None,
            status_pub: Publisher::for_topic(&node, &names).expect("status publisher"),
            set_sub: Subscriber::for_topic(&node, &names).expect("set subscriber"),
            cloud_sub: Subscriber::for_topic(&node, &names).expect("cloud subscriber"),
            node,
            args: ["--prefix", prefix.as_str()]
                .iter()
                .chain(args)
                .map(|s| s.to_string())
                .collect(),
            names,
            child: None,
            log,
            status,
            last_status_at: None,
            cloud_seq: 0,
            frame_seq: 0,
            sets: Vec::new(),
            clouds: Vec::new(),
        };
        peer.spawn();
        peer
    }

    fn spawn(&mut self) {
        let log = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&self.log)
            .expect("log file");
        let err = log.try_clone().expect("log file");
        let child = Command::new(binary("bdg-inference"))
            .args(&self.args)
            .stdin(Stdio::null())
            .stdout(Stdio::from(log))
            .stderr(Stdio::from(err))
            .spawn()
            .expect("bdg-inference starts");
        self.child = Some(child);
    }

    /// `kill -9` the process, reap it, and remove what it left in shared memory (so its ports
    /// no longer count as connected).
    pub fn kill(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
        shm_schema::ports::remove_dead_nodes();
    }

    /// Start it again with the same arguments, on the same prefix.
    pub fn restart(&mut self) {
        assert!(self.child.is_none(), "still running");
        self.spawn();
    }

    /// The service names.
    pub fn names(&self) -> &ServiceNames {
        &self.names
    }

    /// The executor state the peer reports from now on.
    pub fn set_executor_state(&mut self, state: ExecutorState) {
        self.status.state = state as u32;
    }

    /// Publish a status when 20 ms have passed, take what arrived, and check the child is
    /// alive. Every new grasp set is answered as a refusing executor would: a rejection
    /// counted in the next status.
    pub fn pump(&mut self) {
        if self
            .last_status_at
            .is_none_or(|at| at.elapsed() >= Duration::from_millis(20))
        {
            self.status.cycle += 1;
            self.status.header = Header::now(self.status.cycle, source::EXECUTOR);
            self.status_pub
                .publish(&self.status)
                .expect("publish status");
            self.last_status_at = Some(Instant::now());
        }
        let mut new_sets = Vec::new();
        self.set_sub
            .for_each_new(|set| new_sets.push(Box::new(*set)))
            .expect("receive sets");
        self.status.rejected_goals += new_sets.len() as u64;
        self.sets.extend(new_sets);
        let clouds = &mut self.clouds;
        self.cloud_sub
            .for_each_new(|cloud| clouds.push(cloud.header))
            .expect("receive clouds");
        if let Some(child) = self.child.as_mut() {
            if let Ok(Some(exit)) = child.try_wait() {
                self.child = None;
                panic!(
                    "bdg-inference exited on its own ({exit}):\n{}",
                    self.log_text()
                );
            }
        }
    }

    /// Pump for `duration`.
    pub fn pump_for(&mut self, duration: Duration) {
        let until = Instant::now() + duration;
        while Instant::now() < until {
            self.pump();
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Pump until bdg-inference's subscribers and publisher are connected (it has started).
    pub fn wait_until_connected(&mut self, timeout: Duration) {
        let deadline = Instant::now() + timeout;
        while self.set_sub.publisher_count() == 0 || self.cloud_pub.subscriber_count() < 2 {
            assert!(
                Instant::now() < deadline,
                "bdg-inference did not connect within {timeout:?}:\n{}",
                self.log_text()
            );
            self.pump();
            std::thread::sleep(Duration::from_millis(5));
        }
        // Its first statuses: the executor is there and Idle.
        self.pump_for(Duration::from_millis(100));
    }

    /// Publish a cloud with `status` and these points; returns its seq.
    pub fn send_cloud(&mut self, status: CloudStatus, points: &[[f32; 3]]) -> u64 {
        self.cloud_seq += 1;
        let seq = self.cloud_seq;
        self.cloud_pub
            .publish_in_place(|cloud| {
                cloud.header = Header::now(seq, source::PERCEPTION);
                cloud.status = status as u32;
                cloud.count = points.len() as u32;
                cloud.points_in_torso[..points.len()].copy_from_slice(points);
            })
            .expect("publish cloud");
        seq
    }

    /// Publish a camera frame (its header seq is set here); returns the seq.
    pub fn send_frame(&mut self, frame: &mut RgbdFrame) -> u64 {
        self.frame_seq += 1;
        frame.header = Header::now(self.frame_seq, source::SIMULATOR);
        frame.frame_index = self.frame_seq;
        if self.frame_pub.is_none() {
            let publisher = Publisher::for_topic(&self.node, &self.names).expect("frame publisher");
            self.frame_pub = Some(publisher);
        }
        if let Some(publisher) = &self.frame_pub {
            publisher.publish(frame).expect("publish frame");
        }
        self.frame_seq
    }

    /// Pump until a grasp set for the cloud `cloud_seq` has arrived, and then until the
    /// refusal has gone out with the next statuses (bdg-inference serves the next cloud only
    /// once the executor answered); returns the set.
    pub fn wait_set_for(&mut self, cloud_seq: u64, timeout: Duration) -> ReceivedSet {
        let deadline = Instant::now() + timeout;
        loop {
            self.pump();
            if let Some(set) = self.sets.iter().find(|s| s.cloud_seq == cloud_seq) {
                let set = set.clone();
                self.pump_for(Duration::from_millis(100));
                return set;
            }
            assert!(
                Instant::now() < deadline,
                "no grasp set for cloud {cloud_seq} within {timeout:?} (got {:?}):\n{}",
                self.sets.iter().map(|s| s.cloud_seq).collect::<Vec<_>>(),
                self.log_text()
            );
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Every grasp set received.
    pub fn sets(&self) -> &[ReceivedSet] {
        &self.sets
    }

    /// Headers of every cloud received (from a `--perception` process).
    pub fn clouds(&self) -> &[Header] {
        &self.clouds
    }

    /// What the process wrote so far.
    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for InferencePeer {
    fn drop(&mut self) {
        if let Some(child) = &self.child {
            // SAFETY: kill(2) on a child we started and have not reaped.
            unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
        }
        if let Some(mut child) = self.child.take() {
            let deadline = Instant::now() + Duration::from_secs(3);
            while matches!(child.try_wait(), Ok(None)) && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(10));
            }
            let _ = child.kill();
            let _ = child.wait();
        }
        if std::thread::panicking() {
            eprintln!("---- bdg-inference log ----\n{}", self.log_text());
        }
        let _ = std::fs::remove_file(&self.log);
    }
}
