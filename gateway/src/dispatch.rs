//! Hands each query to one worker, the most recently idle one first.
//!
//! Why not one shared queue: the daemon's batching window waits (up to
//! `batching.max_wait_us`) for every *connected* client to send, and each
//! gateway worker is a connected client. With a shared queue the workers take
//! turns, all of them connect, and a lone remote request waits out the window
//! for batch mates that never come (0.65 ms of a 1 ms round trip, measured).
//! Taking the last idle worker first keeps as few workers — and daemon
//! connections — busy as the load needs: one at a time uses one.
//!
//! When every worker is busy, queries wait in a bounded backlog, which busy
//! workers drain before going idle; beyond the bound [`Outbox::offer`] hands
//! the query back so the caller can answer `Busy`. Both sides take the one
//! lock, so a query is never left in the backlog while a worker sleeps.

use std::collections::VecDeque;
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex, PoisonError};

struct State<T> {
    /// Idle workers, the most recently idle last.
    idle: Vec<usize>,
    backlog: VecDeque<T>,
    bound: usize,
}

/// The producer side (the queryable's callback). Dropping it lets every
/// worker finish the backlog and then see [`Inbox::next`] return `None`.
pub struct Outbox<T> {
    senders: Vec<Sender<T>>,
    state: Arc<Mutex<State<T>>>,
}

/// One worker's side.
pub struct Inbox<T> {
    id: usize,
    rx: Receiver<T>,
    state: Arc<Mutex<State<T>>>,
}

/// `workers` inboxes and the outbox feeding them, with a backlog of `bound`.
pub fn dispatch<T>(workers: usize, bound: usize) -> (Outbox<T>, Vec<Inbox<T>>) {
    let state = Arc::new(Mutex::new(State {
        idle: Vec::with_capacity(workers),
        backlog: VecDeque::with_capacity(bound),
        bound,
    }));
    let (senders, inboxes) = (0..workers)
        .map(|id| {
            let (tx, rx) = channel();
            (
                tx,
                Inbox {
                    id,
                    rx,
                    state: state.clone(),
                },
            )
        })
        .unzip();
    (Outbox { senders, state }, inboxes)
}

impl<T> Outbox<T> {
    /// Gives `job` to the last idle worker, or queues it; hands it back when
    /// the backlog is full (or the chosen worker is gone).
    pub fn offer(&self, job: T) -> Result<(), T> {
        let mut s = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        match s.idle.pop() {
            Some(w) => {
                drop(s);
                self.senders[w].send(job).map_err(|e| e.0)
            }
            None if s.backlog.len() < s.bound => {
                s.backlog.push_back(job);
                Ok(())
            }
            None => Err(job),
        }
    }
}

impl<T> Inbox<T> {
    /// The next job: from the backlog, else (going idle) from the outbox;
    /// `None` once the outbox is dropped and nothing is left.
    pub fn next(&self) -> Option<T> {
        {
            let mut s = self.state.lock().unwrap_or_else(PoisonError::into_inner);
            if let Some(job) = s.backlog.pop_front() {
                return Some(job);
            }
            s.idle.push(self.id);
        }
        self.rx.recv().ok()
    }

    pub fn id(&self) -> usize {
        self.id
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    /// Runs `inboxes` on threads; each reports (worker, job) as it takes one.
    fn spawn(inboxes: Vec<Inbox<u32>>, hold: std::sync::mpsc::Receiver<()>) -> Receiver<(usize, u32)> {
        let (tx, rx) = channel();
        let hold = Arc::new(Mutex::new(hold));
        for inbox in inboxes {
            let (tx, hold) = (tx.clone(), hold.clone());
            std::thread::spawn(move || {
                while let Some(job) = inbox.next() {
                    tx.send((inbox.id(), job)).unwrap();
                    // Jobs ≥ 100 stay busy until the test releases one.
                    if job >= 100 {
                        let _ = hold.lock().unwrap().recv();
                    }
                }
            });
        }
        rx
    }

    fn wait_idle(out: &Outbox<u32>, n: usize) {
        for _ in 0..10_000 {
            if out.state.lock().unwrap().idle.len() == n {
                return;
            }
            std::thread::yield_now();
        }
        panic!("workers never went idle");
    }

    #[test]
    fn one_request_at_a_time_always_goes_to_the_same_worker() {
        let (out, inboxes) = dispatch::<u32>(4, 8);
        let (_release, hold) = channel();
        let done = spawn(inboxes, hold);
        wait_idle(&out, 4);
        let mut used = std::collections::BTreeSet::new();
        for job in 0..20 {
            out.offer(job).unwrap();
            let (w, j) = done.recv_timeout(Duration::from_secs(10)).unwrap();
            assert_eq!(j, job);
            used.insert(w);
            wait_idle(&out, 4);
        }
        assert_eq!(used.len(), 1, "workers used: {used:?}");
    }

    #[test]
    fn busy_workers_drain_the_backlog_and_a_full_one_hands_the_job_back() {
        let (out, inboxes) = dispatch::<u32>(2, 2);
        let (release, hold) = channel();
        let done = spawn(inboxes, hold);
        wait_idle(&out, 2);
        // Two long jobs occupy both workers.
        out.offer(100).unwrap();
        out.offer(101).unwrap();
        let mut got: Vec<u32> = (0..2)
            .map(|_| done.recv_timeout(Duration::from_secs(10)).unwrap().1)
            .collect();
        // Two wait in the backlog; a fifth is handed back (the caller's Busy).
        out.offer(1).unwrap();
        out.offer(2).unwrap();
        assert_eq!(out.offer(3), Err(3));
        release.send(()).unwrap();
        release.send(()).unwrap();
        got.extend((0..2).map(|_| done.recv_timeout(Duration::from_secs(10)).unwrap().1));
        got.sort();
        assert_eq!(got, [1, 2, 100, 101]);
    }

    #[test]
    fn dropping_the_outbox_ends_every_worker_after_the_backlog() {
        let (out, inboxes) = dispatch::<u32>(1, 4);
        // No worker has started: the jobs wait in the backlog.
        out.offer(7).unwrap();
        out.offer(8).unwrap();
        drop(out);
        let inbox = inboxes.into_iter().next().unwrap();
        assert_eq!(inbox.next(), Some(7));
        assert_eq!(inbox.next(), Some(8));
        assert_eq!(inbox.next(), None);
    }
}
