//! The bias feedback's schedule: corrections computed at a tick come into
//! force at the next tick, and the feedback may run on a thread of its own
//! beside the replay ([`Pipelined`]) or inline ([`Lagged`]) with identical
//! results.
//!
//! Owns only the hand-over and that one-tick lag. Observations and track
//! ends are queued in order and sent in chunks; at every tick the queue is
//! flushed and the tick sent, and the replay goes on with the corrections
//! of the tick before, which the bias thread finished while the replay
//! tracked the last second of plots. The replay waits only when the bias
//! thread is more than a tick behind. The bias thread sees the same calls
//! in the same order as inline, and corrections change at the same ticks
//! in both: the estimates and every output are bit-identical whatever the
//! thread count. (A real control loop has the same latency: the plots of a
//! second are corrected with what was known before it.) Must not know what
//! the wrapped feedback computes.
//!
//! Track-specific corrections (`BiasFeedback::track_correction`) read state
//! that every observation changes, so they cannot be answered from a
//! snapshot: a feedback that uses them must run inline, in [`Lagged`],
//! which passes them through live.

use std::panic;
use std::sync::mpsc::{self, Receiver, SyncSender};
use std::thread::{self, JoinHandle};

use crate::model::{BiasFeedback, Observation, PlotCorrection, SensorIdx};

/// Calls queued between two ticks. Nearly every call is an observation, so
/// the few `Ended` calls wasting its size cost less than a box (an
/// allocation per plot) would.
#[derive(Debug, Clone, Copy)]
#[allow(clippy::large_enum_variant)]
enum Call {
    Observe(Observation),
    Ended(u64),
}

enum Msg {
    Calls(Vec<Call>),
    /// Calls still queued, then a tick at this time.
    Tick(Vec<Call>, i64),
}

/// What the bias thread sends back after a tick: every sensor's correction
/// and an emptied queue for reuse.
struct Reply {
    corrections: Vec<PlotCorrection>,
    spare: Vec<Call>,
}

/// Calls per chunk: large enough that the channel costs nothing per
/// observation, small enough that the bias thread keeps pace.
const CHUNK: usize = 2048;

/// A [`BiasFeedback`] running on its own thread; see the module doc.
pub(crate) struct Pipelined<F: BiasFeedback + Send + 'static> {
    tx: Option<SyncSender<Msg>>,
    rx: Receiver<Reply>,
    queue: Vec<Call>,
    spare: Vec<Vec<Call>>,
    corrections: Vec<PlotCorrection>,
    /// A tick was sent whose corrections the replay has not taken yet.
    tick_running: bool,
    handle: Option<JoinHandle<F>>,
}

fn apply<F: BiasFeedback>(inner: &mut F, calls: &[Call]) {
    for c in calls {
        match c {
            Call::Observe(o) => inner.observe(o),
            Call::Ended(id) => inner.track_ended(*id),
        }
    }
}

fn snapshot<F: BiasFeedback>(inner: &F, sensors: usize) -> Vec<PlotCorrection> {
    (0..sensors)
        .map(|s| inner.correction(s as SensorIdx))
        .collect()
}

/// A sensor's entry of a snapshot; none for a sensor it does not know.
fn of_sensor(snapshot: &[PlotCorrection], sensor: SensorIdx) -> PlotCorrection {
    snapshot
        .get(sensor as usize)
        .copied()
        .unwrap_or(PlotCorrection::NONE)
}

impl<F: BiasFeedback + Send + 'static> Pipelined<F> {
    /// Moves `inner` onto a new thread. `sensors` is the number of sensors
    /// whose corrections the replay will ask for. A feedback that answers
    /// track-specific corrections must not be moved (the module doc).
    pub(crate) fn new(inner: F, sensors: usize) -> Self {
        let corrections = snapshot(&inner, sensors);
        // Bounded: the replay can run at most a few chunks ahead, which
        // bounds the memory of queued observations.
        let (tx, in_rx) = mpsc::sync_channel::<Msg>(8);
        // Room for the one reply the replay has not yet asked for, so
        // that the bias thread never blocks on it.
        let (out_tx, rx) = mpsc::sync_channel::<Reply>(2);
        let handle = thread::Builder::new()
            .name("bias-control".into())
            .spawn(move || {
                let mut inner = inner;
                for msg in in_rx {
                    match msg {
                        Msg::Calls(mut calls) => {
                            apply(&mut inner, &calls);
                            calls.clear();
                            // Dropped: the replay side allocates its chunks
                            // and gets spares back with the tick replies.
                            drop(calls);
                        }
                        Msg::Tick(mut calls, t) => {
                            apply(&mut inner, &calls);
                            calls.clear();
                            inner.tick(t);
                            let reply = Reply {
                                corrections: snapshot(&inner, sensors),
                                spare: calls,
                            };
                            if out_tx.send(reply).is_err() {
                                break;
                            }
                        }
                    }
                }
                inner
            })
            .expect("spawning the bias-control thread");
        Pipelined {
            tx: Some(tx),
            rx,
            queue: Vec::with_capacity(CHUNK),
            spare: Vec::new(),
            corrections,
            tick_running: false,
            handle: Some(handle),
        }
    }

    fn take_queue(&mut self) -> Vec<Call> {
        let fresh = self
            .spare
            .pop()
            .unwrap_or_else(|| Vec::with_capacity(CHUNK));
        std::mem::replace(&mut self.queue, fresh)
    }

    fn send(&mut self, msg: Msg) {
        let sent = self.tx.as_ref().map(|tx| tx.send(msg).is_ok());
        if sent != Some(true) {
            self.rethrow();
        }
    }

    /// The bias thread has gone: it panicked. Its panic becomes ours, as
    /// it would have been had the feedback run inline.
    fn rethrow(&mut self) -> ! {
        self.tx = None;
        match self.handle.take().map(JoinHandle::join) {
            Some(Err(payload)) => panic::resume_unwind(payload),
            _ => panic!("the bias-control thread stopped before the replay ended"),
        }
    }

    fn push(&mut self, c: Call) {
        self.queue.push(c);
        if self.queue.len() >= CHUNK {
            let q = self.take_queue();
            self.send(Msg::Calls(q));
        }
    }

    /// Waits for the bias thread to finish every queued call and returns
    /// the feedback, as it would be after running inline.
    pub(crate) fn into_inner(mut self) -> F {
        let q = std::mem::take(&mut self.queue);
        if !q.is_empty() {
            self.send(Msg::Calls(q));
        }
        self.tx = None;
        match self.handle.take().map(JoinHandle::join) {
            Some(Ok(inner)) => inner,
            Some(Err(payload)) => panic::resume_unwind(payload),
            None => unreachable!("the handle is taken only here and in rethrow, which diverges"),
        }
    }
}

impl<F: BiasFeedback + Send + 'static> BiasFeedback for Pipelined<F> {
    fn correction(&self, sensor: SensorIdx) -> PlotCorrection {
        of_sensor(&self.corrections, sensor)
    }

    fn observe(&mut self, obs: &Observation) {
        self.push(Call::Observe(*obs));
    }

    fn track_ended(&mut self, track_id: u64) {
        self.push(Call::Ended(track_id));
    }

    fn tick(&mut self, time_ns: i64) {
        let q = self.take_queue();
        self.send(Msg::Tick(q, time_ns));
        if std::mem::replace(&mut self.tick_running, true) {
            match self.rx.recv() {
                Ok(reply) => {
                    self.corrections = reply.corrections;
                    self.spare.push(reply.spare);
                }
                Err(_) => self.rethrow(),
            }
        }
    }
}

/// A feedback run inline on [`Pipelined`]'s schedule: the corrections of a
/// tick come into force at the next one.
pub(crate) struct Lagged<F: BiasFeedback> {
    inner: F,
    in_force: Vec<PlotCorrection>,
    /// The corrections of the last tick, in force from the next.
    next: Vec<PlotCorrection>,
}

impl<F: BiasFeedback> Lagged<F> {
    pub(crate) fn new(inner: F, sensors: usize) -> Self {
        let in_force = snapshot(&inner, sensors);
        Lagged {
            inner,
            next: in_force.clone(),
            in_force,
        }
    }

    pub(crate) fn into_inner(self) -> F {
        self.inner
    }
}

impl<F: BiasFeedback> BiasFeedback for Lagged<F> {
    fn correction(&self, sensor: SensorIdx) -> PlotCorrection {
        of_sensor(&self.in_force, sensor)
    }

    fn observe(&mut self, obs: &Observation) {
        self.inner.observe(obs);
    }

    fn track_ended(&mut self, track_id: u64) {
        self.inner.track_ended(track_id);
    }

    fn tick(&mut self, time_ns: i64) {
        self.inner.tick(time_ns);
        let fresh = snapshot(&self.inner, self.in_force.len());
        self.in_force = std::mem::replace(&mut self.next, fresh);
    }

    fn track_correction(&self, track_id: u64, sensor: SensorIdx) -> Option<[f64; 2]> {
        self.inner.track_correction(track_id, sensor)
    }
}

impl<F: BiasFeedback + Send + 'static> Drop for Pipelined<F> {
    fn drop(&mut self) {
        // Closing the channel ends the thread; a panic there is not
        // rethrown from a drop (it may run during unwinding already).
        self.tx = None;
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A feedback whose corrections depend on the exact sequence of calls.
    #[derive(Default)]
    struct Recorder {
        log: Vec<(u8, i64)>,
        offset: f64,
        hash: u64,
    }

    impl BiasFeedback for Recorder {
        fn correction(&self, sensor: SensorIdx) -> PlotCorrection {
            PlotCorrection {
                range_offset_m: self.offset + sensor as f64,
                ..PlotCorrection::NONE
            }
        }
        fn observe(&mut self, obs: &Observation) {
            self.log.push((0, obs.time_ns));
            self.hash = self.hash.wrapping_mul(31).wrapping_add(obs.time_ns as u64);
        }
        fn track_ended(&mut self, track_id: u64) {
            self.log.push((1, track_id as i64));
            self.hash = self.hash.wrapping_mul(37).wrapping_add(track_id);
        }
        fn tick(&mut self, time_ns: i64) {
            self.log.push((2, time_ns));
            self.offset = (self.hash % 1000) as f64;
        }
    }

    fn obs(t: i64) -> Observation {
        Observation {
            track_id: 1,
            sensor: 0,
            time_ns: t,
            plot_range_m: 0.0,
            plot_azimuth_rad: 0.0,
            predicted_range_m: 0.0,
            predicted_azimuth_rad: 0.0,
            dx: [0.0; 2],
            cov: [0.0; 4],
            track_xy: [0.0; 2],
            velocity: [0.0; 2],
            dxy_dheight: [0.0; 2],
            dxy_height_sigma: [0.0; 2],
            maneuvering: false,
            group: false,
            confirmed: true,
            reported: Default::default(),
        }
    }

    fn drive(f: &mut dyn BiasFeedback, seen: &mut Vec<f64>) {
        for t in 0..10_000i64 {
            f.observe(&obs(t));
            if t % 97 == 0 {
                f.track_ended(t as u64);
            }
            if t % 1000 == 999 {
                f.tick(t);
            }
            seen.push(f.correction(2).range_offset_m);
        }
    }

    #[test]
    fn same_calls_and_corrections_as_inline() {
        let mut inline = Lagged::new(Recorder::default(), 3);
        let mut a = Vec::new();
        drive(&mut inline, &mut a);
        let mut p = Pipelined::new(Recorder::default(), 3);
        let mut b = Vec::new();
        drive(&mut p, &mut b);
        let threaded = p.into_inner();
        assert_eq!(a, b);
        assert_eq!(inline.into_inner().log, threaded.log);
        assert!(a.iter().any(|&x| x != 2.0), "the corrections did change");
    }

    #[test]
    fn a_tick_comes_into_force_at_the_next() {
        let mut plain = Recorder::default();
        let mut want = Vec::new();
        drive(&mut plain, &mut want);
        let mut lagged = Lagged::new(Recorder::default(), 3);
        let mut got = Vec::new();
        drive(&mut lagged, &mut got);
        // Ticks at calls 999, 1999, ...: what the plain feedback answers
        // from tick k on, the lagged one answers from tick k + 1 on.
        assert_eq!(got[..1999], [2.0; 1999]);
        for k in 1..9 {
            let (t_k, t_next) = (1000 * k - 1, 1000 * (k + 1) - 1);
            assert_eq!(
                got[t_next..t_next + 1000],
                want[t_k..t_k + 1000],
                "tick {k}"
            );
        }
    }

    struct Boom;
    impl BiasFeedback for Boom {
        fn correction(&self, _s: SensorIdx) -> PlotCorrection {
            PlotCorrection::NONE
        }
        fn observe(&mut self, _o: &Observation) {}
        fn track_ended(&mut self, _id: u64) {}
        fn tick(&mut self, _t: i64) {
            panic!("boom in tick");
        }
    }

    #[test]
    fn a_panic_on_the_bias_thread_reaches_the_replay() {
        let mut p = Pipelined::new(Boom, 1);
        // The first tick's corrections are asked for at the second.
        let r = panic::catch_unwind(panic::AssertUnwindSafe(|| {
            p.tick(5);
            p.tick(6);
        }));
        let msg = r.unwrap_err();
        assert_eq!(msg.downcast_ref::<&str>().copied(), Some("boom in tick"));
    }
}
