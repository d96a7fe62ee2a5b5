//! Work spread over threads: the headless simulation is pure and `Send`, so runs go to `jobs`
//! std threads, each taking the next undone item. Results come back to the calling thread in
//! completion order; what a run computes never depends on which thread ran it or when.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;

/// Worker threads to use for `jobs`: `0` means every core.
pub fn threads(jobs: usize) -> usize {
    if jobs > 0 {
        jobs
    } else {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    }
}

/// Run `work(i)` for every `i` in `0..n` on `jobs` threads (0: every core), calling
/// `on_done(i, result)` on this thread as each finishes. The first error (from `work` or
/// `on_done`) stops the hand-out of new items; the runs in progress finish, and it is returned.
pub fn run<R: Send, E: Send>(
    n: usize,
    jobs: usize,
    work: impl Fn(usize) -> Result<R, E> + Sync,
    mut on_done: impl FnMut(usize, R) -> Result<(), E>,
) -> Result<(), E> {
    let threads = threads(jobs).min(n.max(1));
    let next = AtomicUsize::new(0);
    let stop = AtomicBool::new(false);
    let (tx, rx) = mpsc::channel::<(usize, Result<R, E>)>();
    std::thread::scope(|scope| {
        for _ in 0..threads {
            let tx = tx.clone();
            let (next, stop, work) = (&next, &stop, &work);
            scope.spawn(move || {
                while !stop.load(Ordering::Relaxed) {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= n {
                        break;
                    }
                    let r = work(i);
                    let failed = r.is_err();
                    if tx.send((i, r)).is_err() || failed {
                        break;
                    }
                }
            });
        }
        drop(tx);
        let mut first_err = None;
        // Receive until every worker has hung up, so none is left blocked.
        for (i, r) in rx {
            if first_err.is_some() {
                continue;
            }
            match r.and_then(|v| on_done(i, v)) {
                Ok(()) => {}
                Err(e) => {
                    stop.store(true, Ordering::Relaxed);
                    first_err = Some(e);
                }
            }
        }
        first_err.map_or(Ok(()), Err)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_item_once_and_the_first_error_stops_the_rest() {
        let mut seen = vec![0u32; 100];
        run(
            100,
            3,
            |i| Ok::<_, String>(i * 2),
            |i, v| {
                assert_eq!(v, i * 2);
                seen[i] += 1;
                Ok(())
            },
        )
        .unwrap();
        assert!(seen.iter().all(|&n| n == 1));
        let mut done = 0;
        let e = run(
            1000,
            2,
            |i| {
                if i == 5 {
                    Err(format!("run {i}"))
                } else {
                    Ok(i)
                }
            },
            |_, _| {
                done += 1;
                Ok(())
            },
        )
        .unwrap_err();
        assert_eq!(e, "run 5");
        assert!(done < 1000, "stopped early: {done}");
        run(0, 0, |_| Ok::<(), ()>(()), |_, _| Ok(())).unwrap();
    }
}
