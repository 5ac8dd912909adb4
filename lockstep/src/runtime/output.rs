//! A component's outputs, and its view of the clock.

use super::*;

/// A clocked output.
pub struct Output<T: Sample> {
    publisher: Publisher<ipc::Service, T, FrameHeader>,
    notifier: Notifier<ipc::Service>,
    notify: bool,
    /// A component's current tick and role flags (from its clock); `None` in the orchestrator.
    pub(super) current: Option<std::rc::Rc<std::cell::Cell<(u64, u32)>>>,
    repeat: std::cell::RefCell<crate::faults::Repeat<T>>,
}

impl<T: Sample> Output<T> {
    pub(super) fn open(service: &PubSubFactory<T>, event: &EventFactory) -> Result<Self, RuntimeError> {
        let open = |e: String| RuntimeError::Open { topic: T::TOPIC, reason: e };
        let publisher = service.publisher_builder().create().map_err(|e| open(e.to_string()))?;
        let notifier = event.notifier_builder().create().map_err(|e| open(e.to_string()))?;
        Ok(Output {
            publisher,
            notifier,
            notify: true,
            current: None,
            repeat: std::cell::RefCell::new(crate::faults::Repeat::new()),
        })
    }

    /// The orchestrator's output on a service it created.
    pub fn host(pubsub: &PubSubFactory<T>, event: &EventFactory) -> Result<Self, RuntimeError> {
        Self::open(pubsub, event)
    }

    /// Publishes one sample (a zero-copy loan, stamped with the wall clock in its header) and
    /// wakes the consumers. While the scenario stalls this role, the previous sample goes out
    /// again instead, restamped and flagged [`crate::samples::status::STALLED`].
    pub fn publish(&self, value: &T) -> Result<(), RuntimeError> {
        self.send(value, FrameHeader::now())?;
        self.wake()
    }

    /// Publishes one sample, stamped with the wall clock and `next_due_wall_ns` (on the clock
    /// of a paced run: when the next tick is due, which the components' waits use; else 0),
    /// without waking the consumers: the orchestrator publishes its clock ticks in batches and
    /// wakes them once per batch ([`Output::wake`]), not once per tick.
    pub fn publish_quietly(&self, value: &T, next_due_wall_ns: u64) -> Result<(), RuntimeError> {
        self.send(value, FrameHeader { next_due_wall_ns, ..FrameHeader::now() })
    }

    /// Wakes the consumers (if any may be asleep: not when they all spin).
    pub fn wake(&self) -> Result<(), RuntimeError> {
        if self.notify {
            self.notifier.notify().map_err(|e| RuntimeError::Io { topic: T::TOPIC, reason: e.to_string() })?;
        }
        Ok(())
    }

    fn send(&self, value: &T, header: FrameHeader) -> Result<(), RuntimeError> {
        let mut value = value;
        let stalled_value;
        if let Some(current) = &self.current {
            let (k, flags) = current.get();
            let stalled = flags & crate::samples::RoleFlag::Stalled as u32 != 0 && value.tick() == k;
            stalled_value = self.repeat.borrow_mut().apply(value.tick(), stalled, *value);
            value = &stalled_value;
        }
        let io = |e: String| RuntimeError::Io { topic: T::TOPIC, reason: e };
        let mut sample = self.publisher.loan_uninit().map_err(|e| io(e.to_string()))?;
        *sample.user_header_mut() = header;
        sample.write_payload(*value).send().map_err(|e| io(e.to_string()))?;
        Ok(())
    }

    /// Sets whether each send also notifies the topic's event (not needed when every consumer
    /// spins).
    pub fn set_wait(&mut self, wait: WaitStrategy) {
        self.notify = wait.notifies();
    }
}

/// The simulated clock as a component of role `R` sees it.
pub struct Clock<R: RoleKind> {
    pub(super) input: Input<ClockSample>,
    /// The batch taken last (boxed: it is ~9 KB) and how many of its ticks were handed out.
    pub(super) batch: Box<ClockSample>,
    pub(super) taken: usize,
    /// The tick expected next; `None` before the first (a component restarted mid-run starts
    /// at whatever tick the orchestrator resumes with).
    pub(super) next: Option<u64>,
    pub(super) role: core::marker::PhantomData<R>,
    pub(super) current: std::rc::Rc<std::cell::Cell<(u64, u32)>>,
}

impl<R: RoleKind> Clock<R> {
    /// Waits for the next tick and returns this role's view of it (its clock drift applied, see
    /// [`crate::view`]); `None` when the run is over.
    pub fn next_tick(&mut self) -> Result<Option<R::Tick>, RuntimeError> {
        loop {
            let tick = self.take()?;
            // A stop marker ends the run whatever its tick (an aborted run sends one early).
            if tick.is_stop() {
                return Ok(None);
            }
            let expected = self.next.unwrap_or(tick.tick);
            match tick.tick {
                k if k == expected => {
                    self.next = Some(k + 1);
                    self.current.set((k, tick.faults.role(R::ROLE).flags));
                    return Ok(Some(R::Tick::from_wire(&tick)));
                }
                k if k < expected => continue,
                k => return Err(RuntimeError::Desync { topic: ClockSample::TOPIC, expected, got: k }),
            }
        }
    }

    /// The next tick of the batch in hand, or of the next batch once it is used up.
    fn take(&mut self) -> Result<TickSample, RuntimeError> {
        while self.taken >= self.batch.batch().len() {
            // A paced run's previous clock sample said when this one is due.
            let due_wall_ns = self.input.next_due_wall_ns;
            *self.batch = self.input.wait_next_due(due_wall_ns)?;
            self.taken = 0;
        }
        self.taken += 1;
        Ok(self.batch.ticks[self.taken - 1])
    }
}
