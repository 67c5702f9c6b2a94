/// The allocator: a no-op rerun of a 10⁵-instance sweep makes millions of
/// small allocations on its worker threads, where glibc grows each thread's
/// heap a page (and an `mprotect`) at a time (README, "Dependencies").
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() {
    // Rust ignores SIGPIPE, so `bpmcal … | head` would panic on the closed
    // pipe; restore the default (exit quietly), as command-line tools do.
    #[cfg(unix)]
    // SAFETY: setting a signal disposition to its default before any thread
    // starts has no preconditions.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    std::process::exit(bpmcal::cli::main());
}
