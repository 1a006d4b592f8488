//! Decodes the store on a thread of its own: an iterator run ahead of its
//! consumer, handing over items in chunks through a bounded channel. Owns
//! only the hand-over; the items and their order are the inner iterator's,
//! so a replay reading through it sees exactly the same stream.

use std::sync::mpsc::{self, Receiver};
use std::thread::{self, JoinHandle};

/// Items per hand-over: the channel then costs nothing per plot.
const CHUNK: usize = 4096;
/// Chunks decoded ahead at most: bounds the memory to a few MB.
const AHEAD: usize = 4;

/// Items of an iterator that runs on its own thread; see the module doc.
pub(crate) struct Prefetched<T: Send + 'static> {
    rx: Option<Receiver<Vec<T>>>,
    current: std::vec::IntoIter<T>,
    handle: Option<JoinHandle<()>>,
}

impl<T: Send + 'static> Prefetched<T> {
    pub(crate) fn new<I>(inner: I) -> Self
    where
        I: Iterator<Item = T> + Send + 'static,
    {
        let (tx, rx) = mpsc::sync_channel::<Vec<T>>(AHEAD);
        let handle = thread::Builder::new()
            .name("store-reader".into())
            .spawn(move || {
                let mut inner = inner;
                loop {
                    let chunk: Vec<T> = inner.by_ref().take(CHUNK).collect();
                    let last = chunk.len() < CHUNK;
                    // A closed channel: the consumer stopped early.
                    if chunk.is_empty() || tx.send(chunk).is_err() || last {
                        break;
                    }
                }
            })
            .expect("spawning the store-reader thread");
        Prefetched {
            rx: Some(rx),
            current: Vec::new().into_iter(),
            handle: Some(handle),
        }
    }
}

impl<T: Send + 'static> Iterator for Prefetched<T> {
    type Item = T;

    fn next(&mut self) -> Option<T> {
        loop {
            if let Some(x) = self.current.next() {
                return Some(x);
            }
            let rx = self.rx.as_ref()?;
            match rx.recv() {
                Ok(chunk) => self.current = chunk.into_iter(),
                Err(_) => {
                    // The reader ended: normally, or by a panic, which
                    // becomes the consumer's (as it would inline).
                    self.rx = None;
                    if let Some(Err(payload)) = self.handle.take().map(JoinHandle::join) {
                        std::panic::resume_unwind(payload);
                    }
                    return None;
                }
            }
        }
    }
}

impl<T: Send + 'static> Drop for Prefetched<T> {
    fn drop(&mut self) {
        // Unblocks a reader waiting to send, then waits for it.
        self.rx = None;
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_items_in_the_same_order() {
        for n in [0usize, 1, CHUNK - 1, CHUNK, CHUNK + 1, 5 * CHUNK + 17] {
            let got: Vec<usize> = Prefetched::new(0..n).collect();
            assert_eq!(got, (0..n).collect::<Vec<_>>());
        }
    }

    #[test]
    fn stopping_early_ends_the_reader() {
        let mut it = Prefetched::new(0..usize::MAX);
        assert_eq!(it.next(), Some(0));
        drop(it); // must not hang
    }

    #[test]
    fn a_reader_panic_reaches_the_consumer() {
        let it = Prefetched::new((0..10).map(|i| if i == 5 { panic!("bad part") } else { i }));
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| it.collect::<Vec<_>>()));
        assert!(r.is_err());
    }
}
