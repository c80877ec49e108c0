//! Every file the stack's iceoryx2 ports create is its owner's alone: a node, a
//! publish-subscribe service with a publisher and a subscriber, and an event service with a
//! notifier and a listener, used once each; then every entry under the stack's segment prefix in
//! /dev/shm and every file and directory under its iceoryx2 root is checked.

use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::time::Duration;

use shm_schema::access::{ipc_root_dir, shared_memory_prefix, SHM_DIR};
use shm_schema::ports::{open_node, EventQos, Listener, Notifier, Publisher, Subscriber};
use shm_schema::{JointState, ServiceNames, Zeroable};

/// One file system entry and what the test saw on it.
#[derive(Debug)]
struct Entry {
    path: PathBuf,
    mode: u32,
    uid: u32,
    is_dir: bool,
}

fn entry(path: PathBuf) -> Option<Entry> {
    // An entry can vanish while we look (another test process's service going away).
    let meta = std::fs::symlink_metadata(&path).ok()?;
    Some(Entry {
        mode: meta.mode() & 0o7777,
        uid: meta.uid(),
        is_dir: meta.file_type().is_dir(),
        path,
    })
}

fn walk(dir: &Path, out: &mut Vec<Entry>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for item in entries.flatten() {
        if let Some(found) = entry(item.path()) {
            let is_dir = found.is_dir;
            let path = found.path.clone();
            out.push(found);
            if is_dir {
                walk(&path, out);
            }
        }
    }
}

fn shm_entries() -> Vec<Entry> {
    std::fs::read_dir(SHM_DIR)
        .expect("/dev/shm is readable")
        .flatten()
        .filter(|item| {
            item.file_name()
                .to_string_lossy()
                .starts_with(shared_memory_prefix())
        })
        .filter_map(|item| entry(item.path()))
        .collect()
}

#[test]
fn every_file_of_a_node_with_pubsub_and_event_services_is_owner_only() {
    let names =
        ServiceNames::new(&format!("access-test-{}", std::process::id())).expect("valid prefix");
    let node = open_node("access-test").expect("node");
    let publisher = Publisher::<JointState>::for_topic(&node, &names).expect("publisher");
    let subscriber = Subscriber::<JointState>::for_topic(&node, &names).expect("subscriber");
    let event = names.robot_state_event();
    let listener = Listener::create(&node, &event, &EventQos::LOCK_STEP).expect("listener");
    let notifier = Notifier::create(&node, &event, &EventQos::LOCK_STEP).expect("notifier");
    publisher
        .publish_in_place(|state| state.header.seq = 7)
        .expect("publish");
    let mut copy = JointState::zeroed();
    assert!(subscriber.latest_into(&mut copy).expect("receive"));
    assert_eq!(copy.header.seq, 7);
    notifier.notify().expect("notify");
    assert!(listener.wait_timeout(Duration::from_secs(1)).expect("wait") > 0);

    // SAFETY: geteuid has no preconditions.
    let own_uid = unsafe { libc::geteuid() };
    let shm = shm_entries();
    let mut files = Vec::new();
    let root = entry(ipc_root_dir().to_path_buf()).expect("the iceoryx2 root exists");
    walk(ipc_root_dir(), &mut files);

    // What the test must have seen for its checks to mean something.
    assert!(
        shm.iter()
            .any(|e| e.path.to_string_lossy().ends_with(".global_mgmt")),
        "no management segment under {SHM_DIR}/{}*: {shm:#?}",
        shared_memory_prefix()
    );
    assert!(
        shm.len() >= 4,
        "a node with two services makes several segments, saw {shm:#?}"
    );
    assert!(
        files.iter().any(|e| !e.is_dir),
        "no file under {}: {files:#?}",
        ipc_root_dir().display()
    );

    assert_eq!(root.uid, own_uid, "{root:?}");
    assert_eq!(root.mode, 0o700, "the root is private: {root:?}");
    let mut bad = Vec::new();
    for e in shm.iter().chain(files.iter()) {
        let wrong = if e.uid != own_uid {
            Some("not owned by this user")
        } else if e.is_dir && e.mode & 0o022 != 0 {
            Some("directory writable by group or world")
        } else if !e.is_dir && e.mode & 0o077 != 0 {
            Some("file open to group or world")
        } else {
            None
        };
        if let Some(why) = wrong {
            bad.push(format!(
                "{} mode {:o} uid {}: {why}",
                e.path.display(),
                e.mode,
                e.uid
            ));
        }
    }
    assert!(bad.is_empty(), "not owner-only:\n{}", bad.join("\n"));
    eprintln!(
        "checked {} segments under {SHM_DIR}/{}* and {} entries under {}",
        shm.len(),
        shared_memory_prefix(),
        files.len(),
        ipc_root_dir().display()
    );
    drop((publisher, subscriber, listener, notifier, node));
}
