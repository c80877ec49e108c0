//! The `bdg-perception` process over real shared memory: a cloud for every frame, bad frames
//! reported in the status (not fatal), a clean exit on SIGTERM and after `--max-frames`.

use std::io::Read;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use bdg_perception::synthetic::{boxed_copy, copy_frame, SceneObject, Shape, SyntheticScene};
use shm_schema::ports::{open_node, Publisher, Subscriber};
use shm_schema::{source, CloudStatus, Header, ObjectCloud, RgbdFrame, ServiceNames};

fn unique_names(tag: &str) -> ServiceNames {
    let prefix = format!(
        "test-perception-{tag}-{}-{}",
        std::process::id(),
        shm_schema::monotonic_now_ns() % 1_000_000_000
    );
    ServiceNames::new(&prefix).expect("valid prefix")
}

fn spawn(names: &ServiceNames, extra: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_bdg-perception"))
        .args(["--prefix", names.prefix()])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("bdg-perception starts")
}

fn wait_for_exit(child: &mut Child, timeout: Duration) -> std::process::ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().expect("try_wait") {
            return status;
        }
        if start.elapsed() > timeout {
            let _ = child.kill();
            panic!("bdg-perception did not exit within {timeout:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn frames() -> (Box<RgbdFrame>, Box<RgbdFrame>) {
    let scene = SyntheticScene {
        object: Some(SceneObject {
            shape: Shape::Box {
                size_m: [0.30, 0.40, 0.25],
            },
            base_in_torso_m: [0.62, 0.0, 0.0],
            yaw_rad: 0.3,
        }),
        ..SyntheticScene::head_camera(None)
    };
    let (good, _) = scene.render_boxed();
    let mut bad = boxed_copy(&good);
    bad.intrinsics.fx = f64::NAN;
    (good, bad)
}

fn publish(publisher: &Publisher<RgbdFrame>, frame: &RgbdFrame, seq: u64) {
    publisher
        .publish_in_place(|slot| {
            copy_frame(frame, slot);
            slot.header = Header::now(seq, source::SIMULATOR);
        })
        .expect("publish a frame");
}

#[test]
fn every_frame_gets_a_cloud_and_sigterm_exits_cleanly() {
    let names = unique_names("stream");
    let node = open_node("perception-process-test").expect("node");
    let frames_out = Publisher::<RgbdFrame>::for_topic(&node, &names).expect("frame publisher");
    let clouds_in = Subscriber::<ObjectCloud>::for_topic(&node, &names).expect("cloud subscriber");
    let (good, bad) = frames();
    let mut child = spawn(&names, &[]);

    // History is 0: frames sent before the process subscribes are lost, so keep sending.
    let start = Instant::now();
    let (mut valid, mut rejected) = (None, None);
    let mut seq = 0;
    while (valid.is_none() || rejected.is_none()) && start.elapsed() < Duration::from_secs(30) {
        seq += 1;
        let is_good = seq % 2 == 1;
        publish(&frames_out, if is_good { &good } else { &bad }, seq);
        std::thread::sleep(Duration::from_millis(60));
        if let Some(cloud) = clouds_in.latest().expect("receive") {
            assert_eq!(cloud.header.source, source::PERCEPTION);
            let from_good = cloud.frame_seq % 2 == 1;
            if from_good && cloud.status == CloudStatus::Valid as u32 {
                valid = Some((cloud.count, cloud.mask_pixels, cloud.points_in_torso[0]));
            } else if !from_good {
                rejected = Some(cloud.status);
            } else {
                panic!("a good frame gave status {}", cloud.status);
            }
        }
    }
    let (count, mask_pixels, first) = valid.expect("a valid cloud within 30 s");
    assert_eq!(count, 2048);
    assert!(mask_pixels > 50_000, "{mask_pixels}");
    // The box stands on the table, 0.47..0.77 m ahead, below 0.25 m.
    assert!(
        first.iter().all(|v| v.is_finite()) && first[0] > 0.3 && first[2] < 0.3,
        "{first:?}"
    );
    assert_eq!(rejected, Some(CloudStatus::BadIntrinsics as u32));

    // SAFETY: kill(2) on our own child's pid, with a valid signal number.
    let rc = unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
    assert_eq!(rc, 0);
    let status = wait_for_exit(&mut child, Duration::from_secs(10));
    let mut stdout = String::new();
    child
        .stdout
        .take()
        .expect("stdout")
        .read_to_string(&mut stdout)
        .expect("read stdout");
    assert!(status.success(), "{status}: {stdout}");
    assert!(
        stdout.contains("bdg-perception: stopped: frames"),
        "{stdout}"
    );
    assert!(stdout.contains("bad_intrinsics"), "{stdout}");
}

#[test]
fn max_frames_ends_the_process() {
    let names = unique_names("max");
    let node = open_node("perception-process-test-max").expect("node");
    let frames_out = Publisher::<RgbdFrame>::for_topic(&node, &names).expect("frame publisher");
    let (_, bad) = frames();
    let mut child = spawn(&names, &["--max-frames", "2", "--core", "0"]);
    let start = Instant::now();
    let mut seq = 0;
    let status = loop {
        if let Some(status) = child.try_wait().expect("try_wait") {
            break status;
        }
        assert!(start.elapsed() < Duration::from_secs(30), "still running");
        seq += 1;
        publish(&frames_out, &bad, seq);
        std::thread::sleep(Duration::from_millis(30));
    };
    let mut stdout = String::new();
    child
        .stdout
        .take()
        .expect("stdout")
        .read_to_string(&mut stdout)
        .expect("read stdout");
    assert!(status.success(), "{status}: {stdout}");
    assert!(
        stdout.contains("bdg-perception: max frames: frames 2"),
        "{stdout}"
    );
}
