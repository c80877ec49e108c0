//! Event ports: the notifier and the listener that wake the processes on a new sample.

use core::fmt;
use core::time::Duration;

use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;

use super::{service_name, EventFactory, EventQos, Ipc, Label, PortError, RawListener, EVENT_ID};

fn open_event(node: &Node<Ipc>, service: &str, qos: &EventQos) -> Result<EventFactory, PortError> {
    node.service_builder(&service_name(service)?)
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
        .map_err(|source| PortError::OpenEvent {
            service: Label::new(service),
            source,
        })
}

/// Sends wake-ups on an event service.
pub struct Notifier {
    port: iceoryx2::port::notifier::Notifier<Ipc>,
    factory: EventFactory,
    service: Label,
}

impl fmt::Debug for Notifier {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Notifier")
            .field("service", &self.service)
            .finish()
    }
}

impl Notifier {
    /// Open (or create) the event service and add a notifier to it.
    pub fn create(node: &Node<Ipc>, service_name: &str, qos: &EventQos) -> Result<Self, PortError> {
        let factory = open_event(node, service_name, qos)?;
        let port = factory
            .notifier_builder()
            .default_event_id(EVENT_ID)
            .create()
            .map_err(|source| PortError::CreateNotifier {
                service: Label::new(service_name),
                source,
            })?;
        Ok(Notifier {
            port,
            factory,
            service: Label::new(service_name),
        })
    }

    /// The service name.
    pub fn service(&self) -> &Label {
        &self.service
    }

    /// Listeners of the service now (any process): in lock-step, whether the partner is up.
    pub fn listener_count(&self) -> usize {
        self.factory.dynamic_config().number_of_listeners()
    }

    /// Wake every listener; returns how many were notified.
    pub fn notify(&self) -> Result<usize, PortError> {
        self.port.notify().map_err(|source| PortError::Notify {
            service: self.service,
            source,
        })
    }

    /// Connect to listeners that appeared since the last call (`notify` does it lazily, and
    /// connecting allocates; see [`Publisher::update_connections`]).
    pub fn update_connections(&self) -> Result<(), PortError> {
        self.port
            .update_connections()
            .map_err(|source| PortError::Connect {
                service: self.service,
                source,
            })
    }

    /// The raw iceoryx2 notifier.
    pub fn raw(&self) -> &iceoryx2::port::notifier::Notifier<Ipc> {
        &self.port
    }
}

/// Waits for wake-ups on an event service.
pub struct Listener {
    port: RawListener,
    factory: EventFactory,
    service: Label,
}

impl fmt::Debug for Listener {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Listener")
            .field("service", &self.service)
            .finish()
    }
}

impl Listener {
    /// Open (or create) the event service and add a listener to it.
    pub fn create(node: &Node<Ipc>, service_name: &str, qos: &EventQos) -> Result<Self, PortError> {
        let factory = open_event(node, service_name, qos)?;
        let port =
            factory
                .listener_builder()
                .create()
                .map_err(|source| PortError::CreateListener {
                    service: Label::new(service_name),
                    source,
                })?;
        Ok(Listener {
            port,
            factory,
            service: Label::new(service_name),
        })
    }

    /// The service name.
    pub fn service(&self) -> &Label {
        &self.service
    }

    /// Notifiers of the service now (any process).
    pub fn notifier_count(&self) -> usize {
        self.factory.dynamic_config().number_of_notifiers()
    }

    /// Block until at least one event arrives or `timeout` passes (a socket receive with a
    /// timeout: no polling, no allocation); returns the number of notifications drained, 0 on
    /// timeout. A signal ends the wait with an error for which [`PortError::is_interrupt`] holds.
    pub fn wait_timeout(&self, timeout: Duration) -> Result<u64, PortError> {
        let mut notifications = 0u64;
        self.port
            .timed_wait(|event| notifications += event.count, timeout)
            .map_err(|source| PortError::Wait {
                service: self.service,
                source,
            })?;
        Ok(notifications)
    }

    /// Drain pending events without blocking; returns how many notifications were pending.
    pub fn try_drain(&self) -> Result<u64, PortError> {
        let mut notifications = 0u64;
        self.port
            .try_wait(|event| notifications += event.count)
            .map_err(|source| PortError::Wait {
                service: self.service,
                source,
            })?;
        Ok(notifications)
    }

    /// The raw iceoryx2 listener, e.g. to attach to a [`WaitSet`]. Note a `WaitSet` allocates a
    /// small vector on every wake-up, so the real-time loop uses [`Listener::wait_timeout`].
    pub fn raw(&self) -> &RawListener {
        &self.port
    }
}
