//! Results of jobs on the rayon pool, taken in the order the jobs were started: each job sends
//! its one result on its own channel, and the caller keeps the receivers oldest first.

use std::sync::mpsc::{Receiver, TryRecvError};

/// The result of one job: `Some(Some(r))` once it is in; `Some(None)` when the job ended
/// without sending one (it panicked, and its scope or the caller sees that); `None` when it
/// is not in yet and `block` is false. With `block` it waits.
pub fn receive<T>(rx: &Receiver<T>, block: bool) -> Option<Option<T>> {
    if block {
        return Some(rx.recv().ok());
    }
    match rx.try_recv() {
        Ok(r) => Some(Some(r)),
        Err(TryRecvError::Empty) => None,
        Err(TryRecvError::Disconnected) => Some(None),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::mpsc::sync_channel;

    #[test]
    fn a_result_is_in_not_yet_in_or_never_coming() {
        let (tx, rx) = sync_channel::<u8>(1);
        assert_eq!(receive(&rx, false), None, "not in yet");
        tx.send(7).expect("send");
        assert_eq!(receive(&rx, false), Some(Some(7)));
        drop(tx);
        assert_eq!(receive(&rx, false), Some(None), "the sender is gone");
        assert_eq!(receive(&rx, true), Some(None), "waiting ends too");
        let (tx, rx) = sync_channel::<u8>(1);
        let sender = std::thread::spawn(move || tx.send(3));
        assert_eq!(receive(&rx, true), Some(Some(3)), "waits for it");
        sender.join().expect("joins").expect("sent");
    }
}
