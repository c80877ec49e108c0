use super::*;
use crate::messages::{source, Header};
use core::time::Duration;
use std::sync::atomic::{AtomicU32, Ordering};

/// A prefix no other test (or test run) uses, so parallel tests never share a service.
fn unique_names() -> ServiceNames {
    static COUNTER: AtomicU32 = AtomicU32::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let prefix = format!(
        "test-ports-{}-{}-{n}",
        std::process::id(),
        crate::monotonic_now_ns() % 1_000_000_000
    );
    ServiceNames::new(&prefix).expect("valid prefix")
}

fn state(seq: u64) -> JointState {
    let mut state = JointState::zeroed();
    state.header = Header::now(seq, source::SIMULATOR);
    state.position_rad[0] = seq as f64 * 0.01;
    state
}

#[test]
fn latest_returns_the_newest_and_counts_the_skipped() {
    let names = unique_names();
    let node = open_node("ports-test-latest").expect("node");
    let publisher = Publisher::<JointState>::for_topic(&node, &names).expect("publisher");
    let subscriber = Subscriber::<JointState>::for_topic(&node, &names).expect("subscriber");

    assert!(subscriber.latest().expect("receive").is_none());
    assert_eq!(publisher.subscriber_count(), 1);
    assert_eq!(subscriber.publisher_count(), 1);
    for seq in 1..=5 {
        publisher.publish(&state(seq)).expect("publish");
    }
    let latest = subscriber.latest().expect("receive").expect("a sample");
    assert_eq!(latest.header.seq, 5);
    assert_eq!(latest.position_rad[0], 0.05);
    assert_eq!(latest.skipped, 4);
    drop(latest);
    assert!(subscriber.latest().expect("receive").is_none());
    assert_eq!(subscriber.received_total(), 5);
    assert_eq!(subscriber.skipped_total(), 4);
}

#[test]
fn a_full_buffer_keeps_the_newest_samples() {
    let names = unique_names();
    let node = open_node("ports-test-overflow").expect("node");
    let publisher = Publisher::<JointState>::for_topic(&node, &names).expect("publisher");
    let subscriber = Subscriber::<JointState>::for_topic(&node, &names).expect("subscriber");
    // Three times the buffer: newest-wins must neither block nor fail the publisher.
    let n = 3 * Qos::STREAM.subscriber_max_buffer_size as u64;
    for seq in 1..=n {
        publisher
            .publish(&state(seq))
            .expect("publish never fails on overflow");
    }
    let mut copy = JointState::zeroed();
    assert!(subscriber.latest_into(&mut copy).expect("receive"));
    assert_eq!(copy.header.seq, n);
    assert_eq!(
        subscriber.received_total(),
        Qos::STREAM.subscriber_max_buffer_size as u64
    );
    assert!(!subscriber.latest_into(&mut copy).expect("receive"));
    assert_eq!(copy.header.seq, n, "untouched when nothing new");
}

#[test]
fn every_truth_sample_is_visited_in_order() {
    let names = unique_names();
    let node = open_node("ports-test-each").expect("node");
    let publisher = Publisher::<ObjectTruth>::for_topic(&node, &names).expect("publisher");
    let subscriber = Subscriber::<ObjectTruth>::for_topic(&node, &names).expect("subscriber");
    let mut truth = ObjectTruth::zeroed();
    for seq in 1..=40 {
        truth.header.seq = seq;
        publisher.publish(&truth).expect("publish");
    }
    let mut seen = Vec::new();
    let visited = subscriber
        .for_each_new(|sample| seen.push(sample.header.seq))
        .expect("receive");
    assert_eq!(visited, 40);
    assert_eq!(seen, (1..=40).collect::<Vec<u64>>());
    assert_eq!(subscriber.for_each_new(|_| ()).expect("receive"), 0);
    assert_eq!(subscriber.received_total(), 40);
}

#[test]
fn publish_in_place_builds_a_frame_in_shared_memory() {
    let names = unique_names();
    let node = open_node("ports-test-frame").expect("node");
    let publisher = Publisher::<RgbdFrame>::for_topic(&node, &names).expect("publisher");
    let subscriber = Subscriber::<RgbdFrame>::for_topic(&node, &names).expect("subscriber");
    publisher
        .publish_in_place(|frame| {
            frame.header.seq = 7;
            frame.width = crate::IMAGE_WIDTH as u32;
            frame.depth_mm[crate::IMAGE_PIXELS - 1] = 1234;
        })
        .expect("publish");
    let frame = subscriber.latest().expect("receive").expect("a frame");
    assert_eq!(frame.header.seq, 7);
    assert_eq!(frame.depth_mm[crate::IMAGE_PIXELS - 1], 1234);
    assert_eq!(frame.depth_mm[0], 0, "zeroed before fill");
    assert_eq!(frame.rgb[100], 0);
}

#[test]
fn an_event_wakes_a_listener_and_a_quiet_one_times_out() {
    let names = unique_names();
    let node = open_node("ports-test-event").expect("node");
    let listener =
        Listener::create(&node, &names.robot_state_event(), &EventQos::LOCK_STEP).expect("l");
    let notifier =
        Notifier::create(&node, &names.robot_state_event(), &EventQos::LOCK_STEP).expect("n");

    let start = std::time::Instant::now();
    assert_eq!(
        listener
            .wait_timeout(Duration::from_millis(30))
            .expect("wait"),
        0
    );
    assert!(start.elapsed() >= Duration::from_millis(25), "it blocked");

    assert_eq!(notifier.listener_count(), 1);
    assert_eq!(listener.notifier_count(), 1);
    assert_eq!(notifier.notify().expect("notify"), 1);
    let woken = listener.wait_timeout(Duration::from_secs(5)).expect("wait");
    assert!(woken >= 1);
    assert_eq!(listener.try_drain().expect("drain"), 0);
}

#[test]
fn an_event_from_another_thread_wakes_a_blocked_listener() {
    let names = unique_names();
    let service = names.command_event();
    let node = open_node("ports-test-event-thread").expect("node");
    let listener = Listener::create(&node, &service, &EventQos::LOCK_STEP).expect("listener");
    let notifier_thread = std::thread::spawn(move || {
        let node = open_node("ports-test-event-notifier").expect("node");
        let notifier = Notifier::create(&node, &service, &EventQos::LOCK_STEP).expect("n");
        std::thread::sleep(Duration::from_millis(50));
        notifier.notify().expect("notify")
    });
    let start = std::time::Instant::now();
    let woken = listener.wait_timeout(Duration::from_secs(5)).expect("wait");
    assert!(woken >= 1);
    assert!(
        start.elapsed() < Duration::from_secs(4),
        "woken, not timed out"
    );
    assert_eq!(notifier_thread.join().expect("thread"), 1);
}

#[test]
fn mismatched_settings_name_the_service() {
    let names = unique_names();
    let node = open_node("ports-test-mismatch").expect("node");
    let _first = Publisher::<JointState>::for_topic(&node, &names).expect("publisher");
    let greedy = Qos {
        max_subscribers: 1000,
        ..Qos::STREAM
    };
    let err = Subscriber::<JointState>::create(&node, &names.joint_state(), &greedy)
        .expect_err("more subscribers than the service supports");
    let text = err.to_string();
    assert!(text.contains(&names.joint_state()), "{text}");
    // A different payload type on the same name is refused too.
    let err = Subscriber::<HandSense>::create(&node, &names.joint_state(), &Qos::STREAM)
        .expect_err("different payload type");
    assert!(matches!(err, PortError::OpenService { .. }), "{err}");
}

#[test]
fn labels_are_cut_at_a_char_boundary() {
    let long = "é".repeat(100);
    let label = Label::new(&long);
    assert!(label.as_str().len() <= LABEL_CAPACITY);
    assert!(long.starts_with(label.as_str()));
    assert_eq!(Label::new("bdg/robot").to_string(), "bdg/robot");
}

#[test]
fn frame_qos_keeps_shared_memory_bounded() {
    let bytes = Qos::FRAME.samples_per_publisher() * core::mem::size_of::<RgbdFrame>();
    assert!(bytes < 40_000_000, "{bytes}");
}
