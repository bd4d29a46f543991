//! Giving memory back after a peak. glibc's allocator keeps what threads freed in per-thread
//! arenas for reuse rather than returning it to the system, so a server that ran 64 recorded
//! sessions (each with its writer thread) stays at its peak resident size long after they end.
//! After a session's recording is finished, [`give_back`] asks the allocator to return its free
//! pages (`malloc_trim`). Sessions ending together share trims: one runs at a time, and a call
//! during it makes it run once more when done, so the last session's memory is given back too.

use std::sync::atomic::{AtomicBool, Ordering};

static RUNNING: AtomicBool = AtomicBool::new(false);
static AGAIN: AtomicBool = AtomicBool::new(false);

/// Returns the allocator's free pages to the system (see the module), on a thread of its own:
/// the caller (a session ending) does not wait for it.
pub fn give_back() {
    AGAIN.store(true, Ordering::SeqCst);
    if RUNNING.swap(true, Ordering::SeqCst) {
        // A trim runs, and will run again for this call.
        return;
    }
    let spawned = std::thread::Builder::new()
        .name("malloc-trim".into())
        .spawn(trim_while_asked);
    if spawned.is_err() {
        RUNNING.store(false, Ordering::SeqCst);
    }
}

/// Trims while calls came in during the last trim.
fn trim_while_asked() {
    loop {
        AGAIN.store(false, Ordering::SeqCst);
        trim();
        RUNNING.store(false, Ordering::SeqCst);
        // A call between the trim and here found RUNNING set and left it to this thread.
        if !AGAIN.load(Ordering::SeqCst) || RUNNING.swap(true, Ordering::SeqCst) {
            return;
        }
    }
}

/// The one `unsafe` of the server: a call into the C library with no pointer and no
/// precondition.
#[allow(unsafe_code)]
fn trim() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: `malloc_trim` only releases free memory of glibc's allocator; it takes its own
    // locks and may be called from any thread at any time.
    unsafe {
        libc::malloc_trim(0);
    }
}
