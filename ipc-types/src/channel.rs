//! Topics that wake their subscribers: iceoryx2's publish-subscribe with
//! events. Every topic is a publish-subscribe service and an event service
//! of the same name. A [`Sender`] publishes, then notifies the event
//! service; a [`Receiver`] holds the subscriber and a listener, and is
//! attached to its process's WaitSet, so a service sleeps until a sample
//! has arrived.

use core::fmt::Debug;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::ReceiveError;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;

use crate::open::IpcError;

/// A topic of fixed-size payloads with its event service.
pub struct Channel<T: Debug + ZeroCopySend + 'static> {
    pub(crate) name: &'static str,
    pub(crate) pubsub: PortFactory<ipc::Service, T, ()>,
    pub(crate) event: EventFactory<ipc::Service>,
}

/// A topic of slices with a header, with its event service.
pub struct SliceChannel<T: Debug + ZeroCopySend + 'static, H: Debug + ZeroCopySend + 'static> {
    pub(crate) name: &'static str,
    pub(crate) pubsub: PortFactory<ipc::Service, [T], H>,
    pub(crate) event: EventFactory<ipc::Service>,
}

fn port_error(name: &'static str, kind: &'static str, e: impl core::fmt::Display) -> IpcError {
    IpcError::Port {
        name,
        kind,
        reason: e.to_string(),
    }
}

impl<T: Debug + ZeroCopySend + 'static> Channel<T> {
    /// The topic's name.
    pub fn name(&self) -> &'static str {
        self.name
    }

    /// A publisher that wakes the subscribers.
    pub fn sender(&self) -> Result<Sender<T>, IpcError> {
        Ok(Sender {
            name: self.name,
            publisher: self
                .pubsub
                .publisher_builder()
                .create()
                .map_err(|e| port_error(self.name, "publisher", e))?,
            notifier: self
                .event
                .notifier_builder()
                .create()
                .map_err(|e| port_error(self.name, "notifier", e))?,
        })
    }

    /// A subscriber with the listener that says when samples came.
    pub fn receiver(&self) -> Result<Receiver<T>, IpcError> {
        Ok(Receiver {
            name: self.name,
            subscriber: self
                .pubsub
                .subscriber_builder()
                .create()
                .map_err(|e| port_error(self.name, "subscriber", e))?,
            listener: self
                .event
                .listener_builder()
                .create()
                .map_err(|e| port_error(self.name, "listener", e))?,
        })
    }
}

impl<T: Debug + ZeroCopySend + 'static, H: Debug + ZeroCopySend + 'static> SliceChannel<T, H> {
    /// The topic's name.
    pub fn name(&self) -> &'static str {
        self.name
    }

    /// A publisher of slices of up to `max_len` elements.
    pub fn sender(&self, max_len: usize) -> Result<SliceSender<T, H>, IpcError> {
        Ok(SliceSender {
            name: self.name,
            publisher: self
                .pubsub
                .publisher_builder()
                .initial_max_slice_len(max_len)
                .create()
                .map_err(|e| port_error(self.name, "publisher", e))?,
            notifier: self
                .event
                .notifier_builder()
                .create()
                .map_err(|e| port_error(self.name, "notifier", e))?,
        })
    }

    /// A subscriber with the listener that says when samples came.
    pub fn receiver(&self) -> Result<SliceReceiver<T, H>, IpcError> {
        Ok(SliceReceiver {
            name: self.name,
            subscriber: self
                .pubsub
                .subscriber_builder()
                .create()
                .map_err(|e| port_error(self.name, "subscriber", e))?,
            listener: self
                .event
                .listener_builder()
                .create()
                .map_err(|e| port_error(self.name, "listener", e))?,
        })
    }
}

/// Publishes fixed-size samples and wakes the topic's receivers.
pub struct Sender<T: Debug + ZeroCopySend + 'static> {
    name: &'static str,
    publisher: Publisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
}

impl<T: Debug + ZeroCopySend + 'static> Sender<T> {
    /// Publishes a copy of `value`, then wakes the receivers.
    pub fn send_copy(&self, value: T) -> Result<(), IpcError> {
        self.publisher
            .send_copy(value)
            .map_err(|e| port_error(self.name, "publisher", e))?;
        self.notifier
            .notify()
            .map_err(|e| port_error(self.name, "notifier", e))?;
        Ok(())
    }
}

/// Publishes slices with a header and wakes the topic's receivers.
pub struct SliceSender<T: Debug + ZeroCopySend + 'static, H: Debug + ZeroCopySend + 'static> {
    name: &'static str,
    publisher: Publisher<ipc::Service, [T], H>,
    notifier: Notifier<ipc::Service>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static, H: Debug + Default + ZeroCopySend + 'static>
    SliceSender<T, H>
{
    /// Publishes `items` under `header` in one sample, then wakes the
    /// receivers.
    pub fn send(&self, header: H, items: &[T]) -> Result<(), IpcError> {
        let mut sample = self
            .publisher
            .loan_slice_uninit(items.len())
            .map_err(|e| port_error(self.name, "publisher", e))?;
        *sample.user_header_mut() = header;
        sample
            .write_from_slice(items)
            .send()
            .map_err(|e| port_error(self.name, "publisher", e))?;
        self.wake()
    }
}

impl<T: Debug + ZeroCopySend + 'static, H: Debug + ZeroCopySend + 'static> SliceSender<T, H> {
    /// Wakes the topic's receivers after a sample went out.
    fn wake(&self) -> Result<(), IpcError> {
        self.notifier
            .notify()
            .map_err(|e| port_error(self.name, "notifier", e))?;
        Ok(())
    }
}

impl<
        T: Debug + ZeroCopySend + Copy + Default + 'static,
        H: Debug + Default + ZeroCopySend + 'static,
    > SliceSender<T, H>
{
    /// Publishes `len` items that `fill` writes straight into the shared
    /// memory of the sample (zero-copy: a camera frame is rendered or
    /// captured where its subscribers read it), under `header`, then wakes
    /// the receivers.
    pub fn send_with(
        &self,
        header: H,
        len: usize,
        fill: impl FnOnce(&mut [T]),
    ) -> Result<(), IpcError> {
        let mut sample = self
            .publisher
            .loan_slice(len)
            .map_err(|e| port_error(self.name, "publisher", e))?;
        *sample.user_header_mut() = header;
        fill(sample.payload_mut());
        sample
            .send()
            .map_err(|e| port_error(self.name, "publisher", e))?;
        self.wake()
    }
}

/// Receives fixed-size samples; attach it to a WaitSet to wake when one
/// comes.
#[derive(Debug)]
pub struct Receiver<T: Debug + ZeroCopySend + 'static> {
    name: &'static str,
    subscriber: Subscriber<ipc::Service, T, ()>,
    listener: Listener<ipc::Service>,
}

impl<T: Debug + ZeroCopySend + 'static> Receiver<T> {
    /// The topic's name.
    pub fn name(&self) -> &'static str {
        self.name
    }

    /// Consumes the wake-ups that came so far. Call it before taking the
    /// waiting samples (a sample published in between wakes the WaitSet
    /// once more, and is not missed), or the WaitSet wakes at once again.
    pub fn clear_wakeups(&self) {
        let _ = self.listener.try_wait(|_| {});
    }

    /// The next waiting sample, if any.
    pub fn receive(&self) -> Result<Option<Sample<ipc::Service, T, ()>>, ReceiveError> {
        self.subscriber.receive()
    }

    /// Calls `f` with each waiting sample, at most `max` of them; `Ok(true)`
    /// when it left some waiting (a loop takes them on its next round),
    /// `Ok(false)` when none is left.
    pub fn take_each(&self, max: usize, mut f: impl FnMut(T)) -> Result<bool, ReceiveError>
    where
        T: Copy,
    {
        for _ in 0..max {
            match self.subscriber.receive()? {
                Some(sample) => f(*sample),
                None => return Ok(false),
            }
        }
        Ok(true)
    }
}

impl<T: Debug + ZeroCopySend + 'static> FileDescriptorBased for Receiver<T> {
    fn file_descriptor(&self) -> &FileDescriptor {
        self.listener.file_descriptor()
    }
}

impl<T: Debug + ZeroCopySend + 'static> SynchronousMultiplexing for Receiver<T> {}

/// Receives slices with a header; attach it to a WaitSet to wake when one
/// comes.
#[derive(Debug)]
pub struct SliceReceiver<T: Debug + ZeroCopySend + 'static, H: Debug + ZeroCopySend + 'static> {
    name: &'static str,
    subscriber: Subscriber<ipc::Service, [T], H>,
    listener: Listener<ipc::Service>,
}

impl<T: Debug + ZeroCopySend + 'static, H: Debug + ZeroCopySend + 'static> SliceReceiver<T, H> {
    /// The topic's name.
    pub fn name(&self) -> &'static str {
        self.name
    }

    /// Consumes the wake-ups that came so far (see
    /// [`Receiver::clear_wakeups`]).
    pub fn clear_wakeups(&self) {
        let _ = self.listener.try_wait(|_| {});
    }

    /// The next waiting sample, if any.
    pub fn receive(&self) -> Result<Option<Sample<ipc::Service, [T], H>>, ReceiveError> {
        self.subscriber.receive()
    }

    /// Calls `f` with the header and the items of each waiting sample, at
    /// most `max` of them (see [`Receiver::take_each`]).
    pub fn take_each(&self, max: usize, mut f: impl FnMut(&H, &[T])) -> Result<bool, ReceiveError> {
        for _ in 0..max {
            match self.subscriber.receive()? {
                Some(sample) => f(sample.user_header(), sample.payload()),
                None => return Ok(false),
            }
        }
        Ok(true)
    }
}

impl<T: Debug + ZeroCopySend + 'static, H: Debug + ZeroCopySend + 'static> FileDescriptorBased
    for SliceReceiver<T, H>
{
    fn file_descriptor(&self) -> &FileDescriptor {
        self.listener.file_descriptor()
    }
}

impl<T: Debug + ZeroCopySend + 'static, H: Debug + ZeroCopySend + 'static> SynchronousMultiplexing
    for SliceReceiver<T, H>
{
}
