//! What the recorder counts per service, so that a lost message is never silent: received,
//! lost (seq gaps), restarts (seq went back: a new publisher), dropped (the writer fell
//! behind), first and last seq. Written once a second to `/bdg/recorder` and, at a clean close,
//! as the `bdg.recorder_final` metadata record.

use serde_json::{json, Value};

/// Counts of one service.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ChannelCounts {
    /// The topic the service is recorded as.
    pub topic: &'static str,
    /// Messages taken from the service.
    pub received: u64,
    /// Seqs skipped between two messages taken: the recorder's buffer overflowed (it could not
    /// take them in time), or the publisher never sent them (a simulator DropState fault).
    pub lost: u64,
    /// Times the seq went back (a restarted or a second publisher), never counted as lost.
    pub restarts: u64,
    /// Messages taken but not written because the writer was too far behind.
    pub dropped: u64,
    /// Seq of the first message taken (0: none yet).
    pub first_seq: u64,
    /// Seq of the last message taken.
    pub last_seq: u64,
}

impl ChannelCounts {
    /// Counts for `topic`, nothing seen.
    pub fn new(topic: &'static str) -> Self {
        ChannelCounts {
            topic,
            ..ChannelCounts::default()
        }
    }

    /// Note a message with `seq`.
    pub fn take(&mut self, seq: u64) {
        if self.received == 0 {
            self.first_seq = seq;
        } else if seq > self.last_seq {
            self.lost += seq - self.last_seq - 1;
        } else if seq < self.last_seq {
            self.restarts += 1;
        }
        // The same seq again (a frozen robot state) is neither lost nor a restart.
        self.received += 1;
        self.last_seq = seq;
    }

    fn json(&self) -> Value {
        json!({
            "topic": self.topic, "received": self.received, "lost": self.lost,
            "restarts": self.restarts, "dropped": self.dropped, "first_seq": self.first_seq,
            "last_seq": self.last_seq,
        })
    }
}

/// A snapshot of every service's counts.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecorderStats {
    /// When it was taken, CLOCK_MONOTONIC ns.
    pub stamp_ns: u64,
    /// Seconds since the recorder started.
    pub elapsed_s: f64,
    /// Whether this is the final count of a clean close.
    pub clean_close: bool,
    /// Bytes of messages taken and not yet written.
    pub queued_bytes: u64,
    /// Messages written to the file so far (the writer fills this in).
    pub written_messages: u64,
    /// Per service.
    pub channels: Vec<ChannelCounts>,
}

impl RecorderStats {
    /// As the `/bdg/recorder` JSON.
    pub fn json(&self) -> Value {
        json!({
            "stamp_ns": self.stamp_ns,
            "elapsed_s": crate::json::float(self.elapsed_s),
            "clean_close": self.clean_close,
            "queued_bytes": self.queued_bytes,
            "written_messages": self.written_messages,
            "channels": self.channels.iter().map(ChannelCounts::json).collect::<Vec<_>>(),
        })
    }

    /// Messages lost or dropped on any service.
    pub fn total_lost(&self) -> u64 {
        self.channels.iter().map(|c| c.lost + c.dropped).sum()
    }
}

/// Per-channel counts read back from a `/bdg/recorder` message or the final metadata.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LossRow {
    /// Topic.
    pub topic: String,
    /// Received.
    pub received: u64,
    /// Lost (seq gaps).
    pub lost: u64,
    /// Restarts.
    pub restarts: u64,
    /// Dropped (writer behind).
    pub dropped: u64,
}

/// The channel rows of a `/bdg/recorder` JSON message (None when it has another shape).
pub fn loss_rows(stats: &Value) -> Option<Vec<LossRow>> {
    stats["channels"]
        .as_array()?
        .iter()
        .map(|row| {
            Some(LossRow {
                topic: row["topic"].as_str()?.to_string(),
                received: row["received"].as_u64()?,
                lost: row["lost"].as_u64()?,
                restarts: row["restarts"].as_u64()?,
                dropped: row["dropped"].as_u64()?,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_are_lost_repeats_are_not_and_a_restart_is_counted_apart() {
        let mut counts = ChannelCounts::new("/robot/joint_state");
        for seq in [5, 6, 6, 9, 10, 1, 2] {
            counts.take(seq);
        }
        assert_eq!(counts.first_seq, 5);
        assert_eq!(counts.received, 7);
        assert_eq!(counts.lost, 2, "7 and 8");
        assert_eq!(counts.restarts, 1);
        assert_eq!(counts.last_seq, 2);
        let stats = RecorderStats {
            channels: vec![counts],
            ..RecorderStats::default()
        };
        let rows = loss_rows(&stats.json()).expect("rows");
        assert_eq!(rows[0].lost, 2);
        assert_eq!(stats.total_lost(), 2);
    }
}
