//! One tick thread's wait: its sockets and its one timer in one kernel wait.
//!
//! On Linux an `epoll` set holds every socket of the thread's stations (edge-triggered: a socket
//! is reported once per arrival, so a socket left unread because its receive budget ran out does
//! not spin the thread) and one `timerfd` (microsecond precision, where tokio's and `epoll_wait`'s
//! own timeouts round up to the millisecond). [`Waiter::wait_until`] sleeps until the deadline or
//! a datagram, whichever comes first, and reports which sockets became readable.
//!
//! Elsewhere a portable fallback sleeps in short steps and reports every socket as possibly
//! readable (the caller reads until `WouldBlock` anyway).
//!
//! No allocation per wait: the event buffer is made once.

use std::io;
use std::net::UdpSocket;
use std::time::Instant;

#[cfg(target_os = "linux")]
pub use linux::{Waiter, set_realtime};
#[cfg(not(target_os = "linux"))]
pub use portable::{Waiter, set_realtime};

#[cfg(target_os = "linux")]
mod linux {
    use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};

    use super::*;

    /// Run the calling thread under `SCHED_FIFO` at `priority` (1..99), as PX4's POSIX build does
    /// for its tasks: a busy shared machine then delays a tick by the kernel's wake-up time, not
    /// by other processes' time slices. Fails without the privilege (CAP_SYS_NICE).
    pub fn set_realtime(priority: i32) -> io::Result<()> {
        let param = libc::sched_param {
            sched_priority: priority,
        };
        // SAFETY: `param` outlives the call; 0 is the calling thread.
        check(unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) })?;
        Ok(())
    }

    /// The timer's token (socket tokens are their index, below this).
    const TIMER: u64 = u64::MAX;

    /// An epoll set of sockets and one timer. See the module docs.
    pub struct Waiter {
        epoll: OwnedFd,
        timer: OwnedFd,
        events: Vec<libc::epoll_event>,
        /// The token of every socket registered, by position (for the portable fallback's API).
        sockets: usize,
    }

    fn check(r: libc::c_int) -> io::Result<libc::c_int> {
        if r < 0 {
            Err(io::Error::last_os_error())
        } else {
            Ok(r)
        }
    }

    impl Waiter {
        /// An empty set with its timer.
        pub fn new() -> io::Result<Self> {
            // SAFETY: plain system calls; each returned descriptor is checked, then owned.
            let epoll =
                unsafe { OwnedFd::from_raw_fd(check(libc::epoll_create1(libc::EPOLL_CLOEXEC))?) };
            // SAFETY: as above.
            let timer = unsafe {
                OwnedFd::from_raw_fd(check(libc::timerfd_create(
                    libc::CLOCK_MONOTONIC,
                    libc::TFD_NONBLOCK | libc::TFD_CLOEXEC,
                ))?)
            };
            let w = Waiter {
                epoll,
                timer,
                events: vec![libc::epoll_event { events: 0, u64: 0 }; 256],
                sockets: 0,
            };
            w.add(w.timer.as_raw_fd(), TIMER, libc::EPOLLIN as u32)?;
            Ok(w)
        }

        fn add(&self, fd: RawFd, token: u64, events: u32) -> io::Result<()> {
            let mut ev = libc::epoll_event { events, u64: token };
            // SAFETY: `ev` outlives the call; the kernel copies it.
            check(unsafe {
                libc::epoll_ctl(self.epoll.as_raw_fd(), libc::EPOLL_CTL_ADD, fd, &mut ev)
            })?;
            Ok(())
        }

        /// Watch `socket` (non-blocking); its readiness is reported as `token`.
        pub fn register(&mut self, socket: &UdpSocket, token: usize) -> io::Result<()> {
            self.sockets = self.sockets.max(token + 1);
            self.add(
                socket.as_raw_fd(),
                token as u64,
                (libc::EPOLLIN | libc::EPOLLET) as u32,
            )
        }

        fn arm(&self, deadline: Instant) -> io::Result<()> {
            let d = deadline.saturating_duration_since(Instant::now());
            // A zero it_value disarms the timer: one nanosecond instead fires at once.
            let ns = d.as_nanos().max(1);
            let spec = libc::itimerspec {
                it_interval: libc::timespec {
                    tv_sec: 0,
                    tv_nsec: 0,
                },
                it_value: libc::timespec {
                    tv_sec: (ns / 1_000_000_000) as libc::time_t,
                    tv_nsec: (ns % 1_000_000_000) as libc::c_long,
                },
            };
            // SAFETY: `spec` outlives the call; a null old value is allowed.
            check(unsafe {
                libc::timerfd_settime(self.timer.as_raw_fd(), 0, &spec, std::ptr::null_mut())
            })?;
            Ok(())
        }

        /// Sleep until `deadline` (`None`: only look, do not sleep) or until a socket becomes
        /// readable; `ready(token)` for each socket reported.
        pub fn wait_until(
            &mut self,
            deadline: Option<Instant>,
            mut ready: impl FnMut(usize),
        ) -> io::Result<()> {
            let timeout = match deadline {
                Some(d) => {
                    self.arm(d)?;
                    -1
                }
                None => 0,
            };
            // SAFETY: the buffer is valid for `len` events.
            let n = unsafe {
                libc::epoll_wait(
                    self.epoll.as_raw_fd(),
                    self.events.as_mut_ptr(),
                    self.events.len() as libc::c_int,
                    timeout,
                )
            };
            if n < 0 {
                let e = io::Error::last_os_error();
                return if e.kind() == io::ErrorKind::Interrupted {
                    Ok(())
                } else {
                    Err(e)
                };
            }
            for ev in &self.events[..n as usize] {
                let token = ev.u64;
                if token == TIMER {
                    let mut expirations = [0u8; 8];
                    // SAFETY: an 8-byte buffer for the timer's expiration count (non-blocking).
                    let _ = unsafe {
                        libc::read(
                            self.timer.as_raw_fd(),
                            expirations.as_mut_ptr().cast(),
                            expirations.len(),
                        )
                    };
                } else if (token as usize) < self.sockets {
                    ready(token as usize);
                }
            }
            Ok(())
        }
    }
}

#[cfg(not(target_os = "linux"))]
mod portable {
    use std::time::Duration;

    use super::*;

    /// Not available here.
    pub fn set_realtime(_priority: i32) -> io::Result<()> {
        Err(io::Error::new(
            io::ErrorKind::Unsupported,
            "SCHED_FIFO is Linux-only here",
        ))
    }

    /// Sleeps in steps of at most 200 us and reports every socket each time.
    pub struct Waiter {
        sockets: usize,
    }

    impl Waiter {
        /// No sockets yet.
        pub fn new() -> io::Result<Self> {
            Ok(Waiter { sockets: 0 })
        }

        /// Watch `socket` as `token`.
        pub fn register(&mut self, _socket: &UdpSocket, token: usize) -> io::Result<()> {
            self.sockets = self.sockets.max(token + 1);
            Ok(())
        }

        /// Sleep until `deadline` (at most 200 us at a time), then report every socket.
        pub fn wait_until(
            &mut self,
            deadline: Option<Instant>,
            mut ready: impl FnMut(usize),
        ) -> io::Result<()> {
            if let Some(d) = deadline {
                let step = d.saturating_duration_since(Instant::now());
                std::thread::sleep(step.min(Duration::from_micros(200)));
            }
            for t in 0..self.sockets {
                ready(t);
            }
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use super::*;

    #[test]
    fn the_timer_wakes_the_wait_at_its_deadline_not_a_millisecond_later() {
        let mut w = Waiter::new().unwrap_or_else(|e| panic!("{e}"));
        let s = UdpSocket::bind("127.0.0.1:0").unwrap_or_else(|e| panic!("{e}"));
        s.set_nonblocking(true).unwrap_or_else(|e| panic!("{e}"));
        w.register(&s, 0).unwrap_or_else(|e| panic!("{e}"));
        let mut lates = Vec::new();
        for _ in 0..50 {
            let deadline = Instant::now() + Duration::from_micros(300);
            let mut n = 0;
            while Instant::now() < deadline {
                w.wait_until(Some(deadline), |_| n += 1)
                    .unwrap_or_else(|e| panic!("{e}"));
            }
            assert_eq!(n, 0, "no datagram came");
            lates.push(deadline.elapsed());
        }
        lates.sort();
        // The median wake is well inside the millisecond a rounded-up timeout would cost (this
        // machine is shared: only the median is asserted).
        assert!(lates[25] < Duration::from_micros(700), "{lates:?}");
    }

    #[test]
    fn a_datagram_ends_the_wait_early_and_names_its_socket() {
        let mut w = Waiter::new().unwrap_or_else(|e| panic!("{e}"));
        let a = UdpSocket::bind("127.0.0.1:0").unwrap_or_else(|e| panic!("{e}"));
        let b = UdpSocket::bind("127.0.0.1:0").unwrap_or_else(|e| panic!("{e}"));
        for s in [&a, &b] {
            s.set_nonblocking(true).unwrap_or_else(|e| panic!("{e}"));
        }
        w.register(&a, 0).unwrap_or_else(|e| panic!("{e}"));
        w.register(&b, 1).unwrap_or_else(|e| panic!("{e}"));
        let to = b.local_addr().unwrap_or_else(|e| panic!("{e}"));
        a.send_to(b"x", to).unwrap_or_else(|e| panic!("{e}"));
        let start = Instant::now();
        let mut got = Vec::new();
        while got.is_empty() && start.elapsed() < Duration::from_secs(2) {
            w.wait_until(Some(Instant::now() + Duration::from_secs(1)), |t| {
                got.push(t)
            })
            .unwrap_or_else(|e| panic!("{e}"));
        }
        assert!(got.contains(&1), "{got:?}");
        assert!(start.elapsed() < Duration::from_millis(500));
    }
}
