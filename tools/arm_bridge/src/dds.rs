//! The bridge's DDS side (rustdds): one participant limited to one interface, a best-effort
//! keep-last-1 reader of `rt/lowstate` and a best-effort keep-last-1 writer of `rt/arm_sdk` or
//! `rt/lowcmd`, with the unitree_hg types encoded by [`crate::idl`] (plain CDR, as the robot's
//! CycloneDDS sends them) through custom adapters.
//!
//! Discovery needs no multicast: rustdds announces itself by unicast to the well-known SPDP
//! ports of 127.0.0.1 (`same_host_loopback`) and, with `with_only_networks`, advertises and
//! multicasts only on the configured interface, so a participant on 127.0.0.1 keeps all its
//! traffic on loopback. A CycloneDDS peer is configured with `AllowMulticast false` and the
//! peer address (see `tests/arm_peer.py`).

use std::net::IpAddr;

use bytes::Bytes;
use rustdds::no_key::{
    DataReader, DataWriter, Decode, DefaultDecoder, DeserializerAdapter, SerializerAdapter,
};
use rustdds::policy::{History, Reliability};
use rustdds::{
    DomainParticipant, DomainParticipantBuilder, QosPolicies, QosPolicyBuilder,
    RepresentationIdentifier, TopicKind,
};

use crate::idl::{
    DecodeError, Image, Layout, LowCmd, LowState, Reader, LOW_CMD_TYPE, LOW_STATE_TYPE,
};

/// The robot's state topic.
pub const LOW_STATE_TOPIC: &str = "rt/lowstate";

/// Most samples taken in one call of [`ArmDds::take_latest_state`].
const MAX_TAKES_PER_CALL: usize = 64;

/// What failed on the DDS side.
#[derive(Debug, thiserror::Error)]
pub enum DdsError {
    /// Creating the participant, a topic, a reader or a writer failed.
    #[error("cannot create the DDS {what}: {reason}")]
    Create {
        /// Which entity.
        what: &'static str,
        /// Why.
        reason: String,
    },
    /// Writing a command failed.
    #[error("cannot write to {topic}: {reason}")]
    Write {
        /// The topic.
        topic: &'static str,
        /// Why.
        reason: String,
    },
}

/// Decodes [`LowState`] from plain CDR of either byte order.
pub struct LowStateAdapter;

/// The decoder object rustdds asks for.
#[derive(Clone, Copy)]
pub struct LowStateDecoder;

impl<'de> Decode<'de, LowState> for LowStateDecoder {
    type Error = DecodeError;

    fn decode_bytes(
        self,
        input_bytes: &'de [u8],
        encoding: RepresentationIdentifier,
    ) -> Result<LowState, DecodeError> {
        let little_endian = match encoding {
            RepresentationIdentifier::CDR_LE => true,
            RepresentationIdentifier::CDR_BE => false,
            other => {
                let [a, b] = other.to_bytes();
                return Err(DecodeError::Encapsulation(u16::from_be_bytes([a, b])));
            }
        };
        LowState::read(&mut Reader::new(input_bytes, little_endian))
    }
}

impl DeserializerAdapter<LowState> for LowStateAdapter {
    type Error = DecodeError;
    type Decoded = LowState;

    fn supported_encodings() -> &'static [RepresentationIdentifier] {
        &[
            RepresentationIdentifier::CDR_LE,
            RepresentationIdentifier::CDR_BE,
        ]
    }

    fn transform_decoded(decoded: LowState) -> LowState {
        decoded
    }
}

impl DefaultDecoder<LowState> for LowStateAdapter {
    type Decoder = LowStateDecoder;
    const DECODER: LowStateDecoder = LowStateDecoder;
}

/// Encodes [`LowCmd`] as little-endian plain CDR.
pub struct LowCmdAdapter;

impl SerializerAdapter<LowCmd> for LowCmdAdapter {
    type Error = std::convert::Infallible;

    fn output_encoding() -> RepresentationIdentifier {
        RepresentationIdentifier::CDR_LE
    }

    fn to_bytes(value: &LowCmd) -> Result<Bytes, Self::Error> {
        let mut image = Image::new(Layout::Cdr);
        value.write(&mut image);
        Ok(Bytes::copy_from_slice(image.bytes()))
    }
}

/// The participant with its reader and writer.
pub struct ArmDds {
    participant: DomainParticipant,
    state_reader: DataReader<LowState, LowStateAdapter>,
    command_writer: DataWriter<LowCmd, LowCmdAdapter>,
    command_topic: &'static str,
}

fn qos() -> QosPolicies {
    QosPolicyBuilder::new()
        .reliability(Reliability::BestEffort)
        .history(History::KeepLast { depth: 1 })
        .build()
}

fn create<T, E: std::fmt::Display>(
    what: &'static str,
    result: Result<T, E>,
) -> Result<T, DdsError> {
    result.map_err(|e| DdsError::Create {
        what,
        reason: e.to_string(),
    })
}

impl ArmDds {
    /// Join `domain_id` on the interface with `interface_address`, read `rt/lowstate` and
    /// write `command_topic`.
    pub fn open(
        domain_id: u16,
        interface_address: IpAddr,
        command_topic: &'static str,
    ) -> Result<Self, DdsError> {
        let participant = create(
            "participant",
            DomainParticipantBuilder::new(domain_id)
                .with_only_networks([interface_address])
                .same_host_loopback(true)
                .build(),
        )?;
        let qos = qos();
        let state_topic = create(
            "rt/lowstate topic",
            participant.create_topic(
                LOW_STATE_TOPIC.to_string(),
                LOW_STATE_TYPE.to_string(),
                &qos,
                TopicKind::NoKey,
            ),
        )?;
        let command_topic_entity = create(
            "command topic",
            participant.create_topic(
                command_topic.to_string(),
                LOW_CMD_TYPE.to_string(),
                &qos,
                TopicKind::NoKey,
            ),
        )?;
        let subscriber = create("subscriber", participant.create_subscriber(&qos))?;
        let publisher = create("publisher", participant.create_publisher(&qos))?;
        let state_reader = create(
            "rt/lowstate reader",
            subscriber.create_datareader_no_key::<LowState, LowStateAdapter>(&state_topic, None),
        )?;
        let command_writer = create(
            "command writer",
            publisher
                .create_datawriter_no_key::<LowCmd, LowCmdAdapter>(&command_topic_entity, None),
        )?;
        Ok(ArmDds {
            participant,
            state_reader,
            command_writer,
            command_topic,
        })
    }

    /// Take every LowState that arrived since the last call; the newest that decoded is left
    /// in `out` (true), and each one that did not is counted in `undecodable`.
    pub fn take_latest_state(&mut self, out: &mut LowState, undecodable: &mut u64) -> bool {
        let mut any = false;
        // Bounded: a reader that kept failing must not hold the loop (keep-last-1 leaves at
        // most a few samples per period).
        for _ in 0..MAX_TAKES_PER_CALL {
            match self.state_reader.take_next_sample() {
                Ok(Some(sample)) => {
                    *out = sample.into_value();
                    any = true;
                }
                Ok(None) => break,
                Err(_) => *undecodable += 1,
            }
        }
        any
    }

    /// Write one command.
    pub fn write(&self, command: LowCmd) -> Result<(), DdsError> {
        self.command_writer
            .write(command, None)
            .map_err(|e| DdsError::Write {
                topic: self.command_topic,
                reason: e.to_string(),
            })
    }

    /// Remote readers of the command topic matched so far (for the start-up log).
    pub fn command_readers(&self) -> usize {
        self.participant
            .discovered_readers()
            .iter()
            .filter(|r| *r.subscription_topic_data.topic_name() == self.command_topic)
            .count()
    }
}
