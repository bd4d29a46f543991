//! Giving memory back after a peak. glibc's allocator keeps what threads freed in per-thread
//! arenas for reuse rather than returning it to the system, so a server that ran 64 recorded
//! sessions (each with its writer thread) stays at its peak resident size long after they end.
//! After a session's recording is finished, [`give_back`] asks the allocator to return its free
//! pages (`malloc_trim`). Sessions ending together share trims: one runs at a time, and a call
//! during it makes it run once more when done, so the last session's memory is given back too.

use std::sync::atomic::{AtomicBool, Ordering};

static RUNNING: AtomicBool = AtomicBool::new(false);
static AGAIN: AtomicBool = AtomicBool::new(false);

/// Returns the allocator's free pages to the system (see the module). Blocking (a few ms on a
/// large heap): call it off the async runtime's workers.
pub fn give_back() {
    AGAIN.store(true, Ordering::SeqCst);
    while AGAIN.load(Ordering::SeqCst) {
        if RUNNING.swap(true, Ordering::SeqCst) {
            // Another thread trims, and will trim again for this call.
            return;
        }
        AGAIN.store(false, Ordering::SeqCst);
        trim();
        RUNNING.store(false, Ordering::SeqCst);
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
