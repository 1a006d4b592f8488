//! Runs a bias feedback (the bias control) on a thread of its own beside
//! the replay, with results identical to running it inline.
//!
//! Owns only the hand-over: observations and track ends are queued in
//! order and sent in chunks; at every tick the queue is flushed, the tick
//! runs on the bias thread, and the replay waits for the corrections it
//! produced before it reads another plot. Corrections therefore change at
//! exactly the points they change inline, and the bias thread sees the same
//! calls in the same order: the estimates are bit-identical. Must not know
//! what the wrapped feedback computes.
//!
//! Track-specific corrections (`BiasFeedback::track_correction`) read state
//! that every observation changes, so they cannot be answered from a
//! snapshot: a feedback that uses them must run inline (see
//! [`Pipelined::new`]).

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

impl<F: BiasFeedback + Send + 'static> Pipelined<F> {
    /// Moves `inner` onto a new thread. `sensors` is the number of sensors
    /// whose corrections the replay will ask for. When `track_corrections`
    /// says the feedback answers track-specific corrections, it must run
    /// inline and is handed back as `Err`.
    pub(crate) fn new(inner: F, sensors: usize, track_corrections: bool) -> Result<Self, F> {
        if track_corrections {
            return Err(inner);
        }
        let corrections = snapshot(&inner, sensors);
        // Bounded: the replay can run at most a few chunks ahead, which
        // bounds the memory of queued observations.
        let (tx, in_rx) = mpsc::sync_channel::<Msg>(8);
        let (out_tx, rx) = mpsc::sync_channel::<Reply>(1);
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
        Ok(Pipelined {
            tx: Some(tx),
            rx,
            queue: Vec::with_capacity(CHUNK),
            spare: Vec::new(),
            corrections,
            handle: Some(handle),
        })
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
        self.corrections
            .get(sensor as usize)
            .copied()
            .unwrap_or(PlotCorrection::NONE)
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
        match self.rx.recv() {
            Ok(reply) => {
                self.corrections = reply.corrections;
                self.spare.push(reply.spare);
            }
            Err(_) => self.rethrow(),
        }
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
        let mut inline = Recorder::default();
        let mut a = Vec::new();
        drive(&mut inline, &mut a);
        let mut p = Pipelined::new(Recorder::default(), 3, false).ok().unwrap();
        let mut b = Vec::new();
        drive(&mut p, &mut b);
        let threaded = p.into_inner();
        assert_eq!(a, b);
        assert_eq!(inline.log, threaded.log);
        assert!(a.iter().any(|&x| x != 2.0), "the corrections did change");
    }

    #[test]
    fn track_corrections_stay_inline() {
        assert!(Pipelined::new(Recorder::default(), 1, true).is_err());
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
        let mut p = Pipelined::new(Boom, 1, false).ok().unwrap();
        let r = panic::catch_unwind(panic::AssertUnwindSafe(|| p.tick(5)));
        let msg = r.unwrap_err();
        assert_eq!(msg.downcast_ref::<&str>().copied(), Some("boom in tick"));
    }
}
