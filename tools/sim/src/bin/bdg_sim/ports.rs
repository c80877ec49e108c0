//! The simulator's shared-memory ports: what it publishes (JointState, HandSense unless the
//! hands go over Modbus, ObjectTruth), what it reads (JointCommand, SimFault, and with
//! `--wait-for-goal` whether a GraspSet went out) and the lock-step events.

use anyhow::{bail, Result};
use iceoryx2::prelude::*;

use bdg_sim::hand_server::quantise_hand_joint_state;
use bdg_sim::{FaultInjector, HandServers, SimWorld};
use shm_schema::ports::{
    open_node_with, EventQos, Ipc, Listener, Notifier, Publisher, SignalHandlingMode, Subscriber,
};
use shm_schema::{
    sim_fault_target, GraspSet, HandSense, Header, JointCommand, JointState, ObjectTruth,
    ServiceNames, SimFault, Zeroable,
};

/// The simulator's ports.
pub(crate) struct Ports {
    pub(crate) node: Node<Ipc>,
    pub(crate) names: ServiceNames,
    pub(crate) joint_state: Publisher<JointState>,
    /// None with `--hands modbus`: bdg-hand-bridge publishes HandSense then.
    pub(crate) hand_sense: Option<Publisher<HandSense>>,
    /// The hands' Modbus servers (`--hands modbus`).
    pub(crate) hand_servers: Option<HandServers>,
    pub(crate) object_truth: Publisher<ObjectTruth>,
    pub(crate) command: Subscriber<JointCommand>,
    pub(crate) faults: Subscriber<SimFault>,
    pub(crate) state_ready: Notifier,
    pub(crate) command_ready: Option<Listener>,
    /// `--wait-for-goal`: the goals going to the executor, only to see that one went out.
    pub(crate) grasp_sets: Option<Subscriber<GraspSet>>,
}

impl Ports {
    pub(crate) fn open(
        names: ServiceNames,
        lock_step: bool,
        wait_for_goal: bool,
        hand_servers: Option<HandServers>,
    ) -> Result<Self> {
        let node = open_node_with("bdg-sim", SignalHandlingMode::Disabled)?;
        let ports = Ports {
            joint_state: Publisher::for_topic(&node, &names)?,
            hand_sense: match hand_servers {
                Some(_) => None,
                None => Some(Publisher::for_topic(&node, &names)?),
            },
            hand_servers,
            object_truth: Publisher::for_topic(&node, &names)?,
            command: Subscriber::for_topic(&node, &names)?,
            faults: Subscriber::for_topic(&node, &names)?,
            state_ready: Notifier::create(&node, &names.robot_state_event(), &EventQos::LOCK_STEP)?,
            command_ready: if lock_step {
                Some(Listener::create(
                    &node,
                    &names.command_event(),
                    &EventQos::LOCK_STEP,
                )?)
            } else {
                None
            },
            grasp_sets: if wait_for_goal {
                Some(Subscriber::for_topic(&node, &names)?)
            } else {
                None
            },
            node,
            names,
        };
        Ok(ports)
    }

    /// Publishes the world's state with `header` (its period's seq and stamp), shaped by the
    /// active faults, and wakes the executor when a robot-state stream went out. Returns whether
    /// it notified.
    pub(crate) fn publish(
        &self,
        world: &SimWorld,
        header: Header,
        faults: &mut FaultInjector,
    ) -> Result<bool> {
        let mut robot_state_sent = false;
        if faults.publishes(sim_fault_target::JOINT_STATE) {
            self.joint_state.publish_in_place(|state| {
                world.fill_joint_state(state);
                if self.hand_servers.is_some() {
                    quantise_hand_joint_state(state);
                }
                state.header = header;
                faults.edit_joint_state(state);
            })?;
            robot_state_sent = true;
        }
        if let Some(servers) = &self.hand_servers {
            // What HandSense would have carried, faults applied, goes out as registers (a
            // withheld HandSense has no register equivalent: the bridge decides staleness).
            let mut sense = HandSense::zeroed();
            world.fill_hand_sense(&mut sense);
            faults.edit_hand_sense(&mut sense);
            servers.refresh(world, &sense);
        } else if let Some(hand_sense) = &self.hand_sense {
            if faults.publishes(sim_fault_target::HAND_SENSE) {
                hand_sense.publish_in_place(|sense| {
                    world.fill_hand_sense(sense);
                    sense.header = header;
                    faults.edit_hand_sense(sense);
                })?;
                robot_state_sent = true;
            }
        }
        self.object_truth.publish_in_place(|truth| {
            world.fill_object_truth(truth);
            truth.header = header;
        })?;
        if robot_state_sent {
            self.state_ready.notify()?;
        }
        Ok(robot_state_sent)
    }

    /// Takes every `SimFault` that arrived (all of them, in order: a Clear followed by a new
    /// fault must not lose the fault) into `faults`, for the period `seq` about to be made.
    pub(crate) fn take_faults(&self, faults: &mut FaultInjector, seq: u64) -> Result<()> {
        loop {
            let fault = match self.faults.raw().receive() {
                Ok(Some(sample)) => *sample.payload(),
                Ok(None) => return Ok(()),
                Err(error) => bail!("cannot receive on {}: {error:?}", self.faults.service()),
            };
            match faults.inject(&fault) {
                Ok(kind) => eprintln!(
                    "bdg-sim: period {seq}: fault {} (target {}, index {}, value {}, {}) applied",
                    kind.name(),
                    fault.target,
                    fault.index,
                    fault.value,
                    match fault.duration_periods {
                        0 => "until cleared".to_owned(),
                        n => format!("{n} periods"),
                    }
                ),
                Err(error) => eprintln!("bdg-sim: period {seq}: fault refused: {error}"),
            }
        }
    }

    /// Connect every port to the peers that exist now. Connecting maps their shared memory and
    /// can take tens of milliseconds on a busy machine; done lazily inside the first publish it
    /// would delay the second state by as much, and an executor already running takes a state
    /// two periods late as stale.
    pub(crate) fn connect(&self) -> Result<()> {
        self.joint_state.update_connections()?;
        if let Some(hand_sense) = &self.hand_sense {
            hand_sense.update_connections()?;
        }
        self.object_truth.update_connections()?;
        self.command.update_connections()?;
        self.faults.update_connections()?;
        self.state_ready.update_connections()?;
        if let Some(grasp_sets) = &self.grasp_sets {
            grasp_sets.update_connections()?;
        }
        Ok(())
    }

    /// Whether a grasp set went out since the last call (false without `--wait-for-goal`).
    pub(crate) fn goal_published(&self) -> Result<bool> {
        match &self.grasp_sets {
            Some(grasp_sets) => Ok(grasp_sets.for_each_new(|_| {})? > 0),
            None => Ok(false),
        }
    }

    /// Number of processes listening for our state events: a lock-step executor.
    pub(crate) fn state_listeners(&self) -> Result<usize> {
        let qos = EventQos::LOCK_STEP;
        let service = self
            .node
            .service_builder(&self.names.robot_state_event().as_str().try_into()?)
            .event()
            .max_notifiers(qos.max_notifiers)
            .max_listeners(qos.max_listeners)
            .max_nodes(qos.max_nodes)
            .event_id_max_value(qos.event_id_max_value)
            .disable_notifier_created_event()
            .disable_notifier_dropped_event()
            .disable_notifier_dead_event()
            .disable_deadline()
            .open_or_create()
            .map_err(|e| {
                anyhow::anyhow!("cannot open {}: {e:?}", self.names.robot_state_event())
            })?;
        Ok(service.dynamic_config().number_of_listeners())
    }
}
